# @package _global_
# dY (Alg. 2) a whole measured error set of the upper level, resampled per training window
# (against the same reference as K_y), instead of Gaussian noise of its measured scale: the
# lower level trains on waypoints that are off as the upper level's are, a few of them a
# wall away (issue 19, item 5; hdiff/tasks/maze2d/__init__.py with_error_keys)
ablation_name: error_keys
method:
  perturb: errors
