# @package _global_
# The upper level trains 20000 steps: large's cpu budget until 2026-12-20 (its Table I rows
# of that date; issue 19), half of its budget now (conf/experiment_task/cpu_maze2d_large.yaml)
ablation_name: upper_steps_20k
experiment:
  upper:
    steps: 20000
