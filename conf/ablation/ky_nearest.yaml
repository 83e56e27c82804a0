# @package _global_
# K_y and dY from the upper level's error against the nearest key set the data
# demonstrates for the task (the window's own or a neighbour's), not against the window's
# own keys only: the choice among routes is not an error of the keys (docs/maze2d.md)
ablation_name: ky_nearest
method:
  ky_reference: nearest
