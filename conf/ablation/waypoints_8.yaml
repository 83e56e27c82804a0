# @package _global_
# 8 Maze2D waypoints instead of the task's default (conf/task/maze2d_*.yaml: umaze
# and large 8, medium 16); the density sweep of issue 19, item 1
ablation_name: waypoints_8
task:
  n_waypoints: 8
