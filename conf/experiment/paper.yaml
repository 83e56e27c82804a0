# The paper's protocol (GPU): 100k steps at batch 32 on Diffuser's UNet (dim 32, 1-4-8).
name: paper
auto_datagen: false
steps: 100000
batch_size: 32
lr: 2.0e-4
ema: {decay: 0.995, every: 10, start: 2000}
diffusion_steps: null
unet: {dim: 32, dim_mults: [1, 4, 8]}
key_encoder: {hidden: 128, out_dim: 64}
upper:
  steps: 100000
  batch_size: 128
  lr: null         # null: experiment.lr
  lr_schedule: constant   # constant | cosine (to 0 at upper.steps): hdiff/planners/module.py
  n_steps: 64
  prediction: eps  # eps | x0 (what the denoiser outputs); Maze2D: conf/experiment_task
  net: {kind: key_transformer, width: 128, n_layers: 4, n_heads: 4}   # hdiff/nets/keynets.py (or kind: temporal_unet)
  cond_dim: 64
  cond_hidden: 128
  cond_freqs: 0      # Fourier features of the task vector (hdiff/nets/encoders.py MLP); 0: none
  report: {n_windows: 1000, samples_per_window: 4, every: 0}   # held-out figures after training;
                                      # every: also every N steps (upper_curve/*; 0: none)
eval: {every: 5000, n_tasks: 10, final_tasks: 100, closed_loop: true, curve_points: 0}   # curve_points: the saved training-efficiency points (0: none)
checkpoint_every: 5000
log_every: 100
num_workers: 2
