# @package _global_
# The upper level trains 40000 steps instead of its scale's per-maze budget (large at cpu
# scale: 20000, still improving there; issue 19, item 2: the budget the upper level needs)
ablation_name: upper_steps_40k
experiment:
  upper:
    steps: 40000
