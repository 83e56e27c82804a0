# @package _global_
# key features off: structured noise only
ablation_name: no_key_features
method:
  key_cond: false
