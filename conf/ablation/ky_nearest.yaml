# @package _global_
# K_y and dY from the mean square of the upper level's errors against the nearest key set
# the data demonstrates for the task (the window's own or a neighbour's), not from the
# Gaussian fitting their bulk (the default's median, docs/maze2d.md)
ablation_name: ky_nearest
method:
  ky_reference: nearest
  ky_estimator: mean_square
