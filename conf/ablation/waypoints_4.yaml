# @package _global_
# 4 Maze2D waypoints instead of 8
ablation_name: waypoints_4
task:
  n_waypoints: 4
