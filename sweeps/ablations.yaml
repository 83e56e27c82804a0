# Ablations of hgpmp, one factor at a time (conf/ablation/*.yaml), on Maze2D umaze.
#   hdiff-train --config-dir sweeps --config-name ablations experiment=cpu
defaults:
  - train
  - _self_

sweep: ablations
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
      task: maze2d_umaze
      method: hgpmp
      ablation: none,ky_window_mean_square,ky_median,ky_nearest,fixed_ky,mahalanobis_only,eps_prediction,ky_x0.1,ky_x10,no_perturb,upper_keys,waypoints_4,waypoints_16,const_accel,qc_x0.1,qc_x10,isotropic_noise,no_key_features
      seed: 0,1,2
