# @package _global_
# K_y scaled by 10 (looser key states)
ablation_name: ky_x10
method:
  ky_scale: 10.0
