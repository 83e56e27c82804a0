# @package _global_
# the data-space MSE term of hgpmp's loss at a tenth of its weight (method.mse_weight 0.1),
# between eq. (16) alone (mahalanobis_only: the network leaves xi as it is) and the default 1;
# measured on medium it moves the plans 0.12 from xi as the default does (results/cpu/README.md)
ablation_name: mse_x0.1
method:
  mse_weight: 0.1
