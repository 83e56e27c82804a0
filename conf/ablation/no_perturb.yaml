# @package _global_
# no (dC, dY) perturbation of the training keys
ablation_name: no_perturb
method:
  perturb: false
