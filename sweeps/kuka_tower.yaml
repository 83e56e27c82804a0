# KUKA towers (issue 21): Diffuser's three 4-block tasks, each stage planned from the state
# pybullet left; 5 methods plus the oracle (method=data) x 3 seeds.  One training per
# method and seed; its final evaluation builds 100 episodes of each tower task.  Launch
# (results/cpu/README.md "KUKA towers"):
#   hdiff-datagen task=kuka_tower data_dir=data
#   hdiff-train --config-dir sweeps --config-name kuka_tower experiment=cpu
#   hdiff-report --sweep kuka_tower --scale cpu --tasks kuka_tower --out results/cpu/kuka_tower \
#       --plans-dir results/cpu/plans --log-to-parent
defaults:
  - train
  - _self_

sweep: kuka_tower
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
      task: kuka_tower
      method: data,gp_mean,hgpmp,diffuser_keycond,diffuser,edmp
      seed: 0,1,2
