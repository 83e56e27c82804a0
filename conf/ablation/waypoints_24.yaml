# @package _global_
# 24 Maze2D waypoints instead of 8
ablation_name: waypoints_24
task:
  n_waypoints: 24
