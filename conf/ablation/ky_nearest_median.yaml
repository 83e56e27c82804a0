# @package _global_
# K_y and dY from the upper level's errors against the nearest demonstrated key set
# (ky_nearest), estimated by the Gaussian that fits their bulk, (median |e| / 0.674)^2
# (ky_median): neither the choice among routes nor the few waypoints in a wall widen K_y
# for every plan (docs/maze2d.md)
ablation_name: ky_nearest_median
method:
  ky_reference: nearest
  ky_estimator: median
