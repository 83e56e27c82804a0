# @package _global_
# The upper level's key transformer with 4 layers: large's cpu default until 2026-12-22
# (Table I's large rows of 2026-12-20, results/cpu/README.md "40k steps as large's
# default"; 13.3 % of held-out sets with a waypoint in a wall at 40k steps over seeds
# 0-2), replaced by 8 layers (conf/experiment_task/cpu_maze2d_large.yaml).  Medium's
# default already is this net.
ablation_name: upper_4_layers
experiment:
  upper:
    net: {kind: key_transformer, width: 128, n_layers: 4, hidden: null, n_blocks: null}
