# @package _global_
# K_y and dY from the Gaussian that fits the bulk of the upper level's errors against the
# windows' own true keys, not against the nearest demonstrated key set (the default): on
# large the choice among routes is no longer a few outliers (docs/maze2d.md)
ablation_name: ky_median
method:
  ky_reference: truth
  ky_estimator: median
