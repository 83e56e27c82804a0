# @package _global_
# The lower level learns only from training windows that pass the scorer's own wall check
# (the swept ball never penetrates a wall; 11-15 % of the data's windows graze one), so
# its target is a plan that would succeed; the upper level, the statistics and q_c still
# see every window (hdiff/pipeline/data.py lower_windows; issue 19: the lower network
# scored about the data's own windows, below ξ, on umaze and medium)
ablation_name: contact_free_windows
method:
  train_windows: contact_free
