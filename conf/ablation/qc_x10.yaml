# @package _global_
# Qc = 10 x the ML estimate
ablation_name: qc_x10
method:
  gp:
    qc_scale: 10.0
