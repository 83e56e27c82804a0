# @package _global_
# The upper level's learning rate decays along a cosine from its scale's rate to 0 at its
# last step (experiment.upper.lr_schedule; hdiff/planners/module.py) instead of staying
# constant (issue 19, item 2: the budget the upper level needs on large).
ablation_name: upper_cosine_lr
experiment:
  upper:
    lr_schedule: cosine
