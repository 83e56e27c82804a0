# @package _global_
# The lower level's UNet at the paper's size (dim 32, mults 1-4-8, about 3.7M parameters,
# Diffuser's) instead of cpu's dim 16, mults 1-2-4, same steps: does the network's
# precision near walls limit it (issue 19)?  The upper level is unchanged and shared.
# Measured (medium seed 0, results/cpu/README.md "Learned keys against true keys"): 87
# against the cpu UNet's 88 and gp_mean's 92; closer to the true windows (0.046 against
# 0.061 rms) but no more successful.
ablation_name: lower_unet_paper
experiment:
  unet: {dim: 32, dim_mults: [1, 4, 8]}
