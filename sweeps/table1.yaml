# Table I: success on 4 tasks x 5 methods (gp_mean: the learning-free reference) x 3 seeds.  Launch (see sweeps/README.md):
#   hdiff-train --config-dir sweeps --config-name table1 experiment=cpu
#   ... hydra/launcher=joblib hydra.launcher.n_jobs=2      # parallel processes
#   ... hydra/launcher=hdiff_slurm                         # SLURM via submitit
defaults:
  - train
  - _self_

sweep: table1
mlflow_experiment: hdiff-sweeps
resume: true                # re-launching skips finished jobs, resumes interrupted ones
progress_bar: false

hydra:
  mode: MULTIRUN
  callbacks:
    sweep_parent:
      _target_: hdiff.pipeline.sweep.SweepParent
  sweeper:
    params:
      task: maze2d_umaze,maze2d_medium,maze2d_large,kuka_stack
      method: diffuser,diffuser_keycond,edmp,hgpmp,gp_mean
      seed: 0,1,2
