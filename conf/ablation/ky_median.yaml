# @package _global_
# K_y and dY from the upper level's errors against the windows' true keys, estimated by the
# Gaussian that fits their bulk, (median |e| / 0.674)^2, not by their mean square: a waypoint
# on another route than the window's widens K_y for every plan under the mean square only
# (hdiff/tasks/maze2d/metrics.py median_variance, docs/maze2d.md)
ablation_name: ky_median
method:
  ky_estimator: median
