# @package _global_
# structured noise off: N(0, I) corruption, key features kept (conditioning only)
ablation_name: isotropic_noise
method:
  structured_noise: false
