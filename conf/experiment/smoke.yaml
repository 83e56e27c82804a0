# Seconds: tests and CI.  A tiny dataset is generated when missing (task.smoke_datagen).
name: smoke
auto_datagen: true
steps: 6
batch_size: 8
lr: 2.0e-4
ema: {decay: 0.995, every: 2, start: 2}
diffusion_steps: 4
unet: {dim: 8, dim_mults: [1, 2, 4]}
key_encoder: {hidden: 32, out_dim: 16}
upper:
  steps: 4
  batch_size: 8
  lr: null         # null: experiment.lr
  lr_schedule: constant   # constant | cosine (to 0 at upper.steps): hdiff/planners/module.py
  n_steps: 4
  prediction: eps  # eps | x0 (what the denoiser outputs); Maze2D: conf/experiment_task
  net: {kind: key_mlp, hidden: 32, n_blocks: 1}   # hdiff/nets/keynets.py (or kind: temporal_unet)
  cond_dim: 16
  cond_hidden: 32
  cond_freqs: 0      # Fourier features of the task vector (hdiff/nets/encoders.py MLP); 0: none
  report: {n_windows: 1000, samples_per_window: 4, every: 0}   # held-out figures after training;
                                      # every: also every N steps (upper_curve/*; 0: none)
eval: {every: 3, n_tasks: 2, final_tasks: 3, closed_loop: false, curve_points: 0}   # curve_points: the saved training-efficiency points (0: none)
checkpoint_every: 3
log_every: 1
num_workers: 0
