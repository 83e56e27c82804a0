# Selection rows (issue 19): every method's trained runs evaluated again with the best of
# N = 8 candidates per task (planner.select_n, hdiff/pipeline/selection.py).  Finished
# training runs are reused (resume), so only the evaluations run; each is its own row,
# <method>+select8, beside the plain one.  Launch after table1 (same store):
#   hdiff-train --config-dir sweeps --config-name selection experiment=cpu
defaults:
  - train
  - _self_

sweep: selection
mlflow_experiment: hdiff-sweeps
resume: true
progress_bar: false
planner:
  select_n: 8

hydra:
  mode: MULTIRUN
  callbacks:
    sweep_parent:
      _target_: hdiff.pipeline.sweep.SweepParent
  sweeper:
    params:
      task: maze2d_umaze,maze2d_medium,maze2d_large
      method: diffuser_keycond,hgpmp,gp_mean,diffuser,edmp
      seed: "0"
