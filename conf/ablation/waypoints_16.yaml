# @package _global_
# 16 Maze2D waypoints instead of 8
ablation_name: waypoints_16
task:
  n_waypoints: 16
