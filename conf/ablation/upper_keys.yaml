# @package _global_
# The lower level trains on one upper-level sample per training window as its waypoints
# (method.perturb=upper) instead of the true ones plus Gaussian dY (Alg. 2): keys that err
# the way the upper level's do (issue 19, item 5)
ablation_name: upper_keys
method:
  perturb: upper
