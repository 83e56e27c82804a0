# @package _global_
# eq. (16) alone: no data-space MSE term (the Mahalanobis norm barely charges offsets)
ablation_name: mahalanobis_only
method:
  mse_weight: 0.0
