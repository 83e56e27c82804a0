# @package _global_
# The upper level's learning rate decays along a cosine from its scale's rate to 0 at its
# last step (experiment.upper.lr_schedule; hdiff/planners/module.py) instead of staying
# constant (issue 19, item 2: the budget the upper level needs on large).  On large, seed 0,
# it did not help: 20.7 / 13.9 % of held-out sets with a waypoint in a wall at 20k / 40k
# steps against the constant rate's 19.3 / 13.0 % (results/cpu/README.md, "The large upper
# level's learning rate").
ablation_name: upper_cosine_lr
experiment:
  upper:
    lr_schedule: cosine
