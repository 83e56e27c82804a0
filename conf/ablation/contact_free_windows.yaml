# @package _global_
# The lower level learns only from training windows that pass the scorer's own wall check
# (the swept ball never penetrates a wall; 18.5 % of medium's training windows graze one), so
# its target is a plan that would succeed; the upper level, the statistics and q_c still
# see every window (hdiff/pipeline/data.py lower_windows; issue 19: the lower network
# scored about the data's own windows, below ξ, on umaze and medium).  Measured (3 seeds,
# medium): 86.7 against 87.7 with all windows, gp_mean 94.3 -- no gain (results/cpu/README.md)
ablation_name: contact_free_windows
method:
  train_windows: contact_free
