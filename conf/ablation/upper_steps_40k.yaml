# @package _global_
# The upper level trains 40000 steps instead of its scale's per-maze budget (issue 19, item 2:
# the budget the upper level needs).  On large at cpu scale this was the ablation that made
# 40000 the default (results/cpu/README.md, "The large upper level at twice the budget"); the
# old budget is `ablation=upper_steps_20k`.
ablation_name: upper_steps_40k
experiment:
  upper:
    steps: 40000
