# @package _global_
# K_y and the dY perturbation fixed by conf/task (not calibrated from the upper level)
ablation_name: fixed_ky
method:
  calibrated_ky: false
