# Table II: velocity MAE on Maze2D (3 mazes x 5 methods x 3 seeds); the runs are the
# Maze2D half of Table I, so after table1 this sweep only re-tags finished jobs.
#   hdiff-train --config-dir sweeps --config-name table2 experiment=cpu
defaults:
  - train
  - _self_

sweep: table2
mlflow_experiment: hdiff-sweeps
resume: true
progress_bar: false

hydra:
  mode: MULTIRUN
  callbacks:
    sweep_parent:
      _target_: hdiff.pipeline.sweep.SweepParent
  sweeper:
    params:
      task: maze2d_umaze,maze2d_medium,maze2d_large
      method: diffuser,diffuser_keycond,edmp,hgpmp,gp_mean
      seed: 0,1,2
