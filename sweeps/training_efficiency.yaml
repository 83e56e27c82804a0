# AR and SR over training (the paper's figure): diffuser vs hgpmp, the evaluation
# callback logging eval/roughness and eval/success_rate on 10 fixed tasks every
# experiment.eval.every steps.
#   hdiff-train --config-dir sweeps --config-name training_efficiency experiment=cpu
defaults:
  - train
  - _self_

sweep: training_efficiency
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
      task: maze2d_umaze,kuka_stack
      method: diffuser,hgpmp,gp_mean
      seed: 0,1,2
