# Training efficiency (issue 20): every learned method plus gp_mean, each lower level saved
# and scored on the final evaluation's 100 tasks at 6 checkpoints (each twice the previous
# step, experiment.eval.curve_points) up to 4x the cpu budget; EDMP scores Diffuser's saved
# network (hdiff/pipeline/reuse.py), so diffuser runs before edmp.  Launch (results/cpu/README.md):
#   hdiff-train --config-dir sweeps --config-name training_efficiency experiment=cpu experiment.steps=8000
#   hdiff-train --config-dir sweeps --config-name training_efficiency experiment=cpu experiment.steps=32000 \
#       task=kuka_stack seed=0
#   hdiff-report --sweep training_efficiency --what training_efficiency --out results/cpu/training_efficiency
defaults:
  - train
  - _self_

sweep: training_efficiency
mlflow_experiment: hdiff-sweeps
resume: true
progress_bar: false
experiment:
  eval:
    curve_points: 6

hydra:
  mode: MULTIRUN
  callbacks:
    sweep_parent:
      _target_: hdiff.pipeline.sweep.SweepParent
  sweeper:
    params:
      task: maze2d_umaze
      method: diffuser,edmp,diffuser_keycond,hgpmp,gp_mean
      seed: 0,1,2
