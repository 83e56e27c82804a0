# @package _global_
# constant-acceleration GP prior instead of constant velocity
ablation_name: const_accel
method:
  gp:
    model: constant_acceleration
