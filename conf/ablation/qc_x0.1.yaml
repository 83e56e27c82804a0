# @package _global_
# Qc = 0.1 x the ML estimate
ablation_name: qc_x0.1
method:
  gp:
    qc_scale: 0.1
