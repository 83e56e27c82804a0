# @package _global_
# K_y and dY from the mean square of the upper level's errors against the windows' own
# true keys: the default until 2026-12-19, which charges every plan the distance between
# routes (docs/maze2d.md, "Choosing K_y's estimate on validation tasks")
ablation_name: ky_window_mean_square
method:
  ky_reference: truth
  ky_estimator: mean_square
