# @package _global_
# K_y scaled by 0.1 (tighter key states)
ablation_name: ky_x0.1
method:
  ky_scale: 0.1
