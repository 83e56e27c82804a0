# Rule keys (issue 19): the lower levels with waypoints from the shortest free-cell path
# (upper_run=graph, docs/maze2d.md) instead of a learned upper level, with K_y calibrated
# from the rule's errors (ablation none) or the task config's (fixed_ky).  Launch:
#   hdiff-train --config-dir sweeps --config-name rule_keys experiment=cpu
#   hdiff-train --config-dir sweeps --config-name rule_keys experiment=cpu method=hgpmp \
#       task=maze2d_medium ablation=fixed_ky
defaults:
  - train
  - _self_

sweep: rule_keys
mlflow_experiment: hdiff-sweeps
resume: true
progress_bar: false
upper_run: graph

hydra:
  mode: MULTIRUN
  callbacks:
    sweep_parent:
      _target_: hdiff.pipeline.sweep.SweepParent
  sweeper:
    params:
      task: maze2d_umaze,maze2d_medium,maze2d_large
      method: gp_mean
      ablation: none,fixed_ky
      seed: "0"
