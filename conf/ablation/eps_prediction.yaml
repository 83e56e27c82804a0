# @package _global_
# eps-prediction of the whitened noise (eq. 16 in its eps form, no MSE term) instead of the
# residual x0
ablation_name: eps_prediction
method:
  prediction: eps
  mse_weight: 0.0
