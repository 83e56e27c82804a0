# Minutes on a 2-core CPU: small UNet (dim 16, mults 1-2-4), short schedule.
name: cpu
auto_datagen: false
steps: 2000
batch_size: 32
lr: 2.0e-4
ema: {decay: 0.995, every: 1, start: 200}   # horizon ~200 steps: 10x less lag than Diffuser's
                                             # every-10 schedule, which lagged ~2000 steps
diffusion_steps: null        # null: the task's (Diffuser: 64 / 256 / 256 for the mazes)
unet: {dim: 16, dim_mults: [1, 2, 4]}
key_encoder: {hidden: 128, out_dim: 64}
upper:
  steps: 10000
  batch_size: 128
  lr: null         # null: experiment.lr
  lr_schedule: constant   # constant | cosine (to 0 at upper.steps): hdiff/planners/module.py
  n_steps: 32
  prediction: eps  # eps | x0 (what the denoiser outputs); Maze2D: conf/experiment_task
  net: {kind: key_mlp, hidden: 256, n_blocks: 3}   # hdiff/nets/keynets.py (or kind: temporal_unet)
  cond_dim: 64
  cond_hidden: 128
  cond_freqs: 0      # Fourier features of the task vector (hdiff/nets/encoders.py MLP); 0: none
  report: {n_windows: 1000, samples_per_window: 4, every: 0}   # held-out figures after training;
                                      # every: also every N steps (upper_curve/*; 0: none)
eval: {every: 500, n_tasks: 10, final_tasks: 100, closed_loop: true, curve_points: 0}   # curve_points: the saved training-efficiency points (0: none)
checkpoint_every: 500
log_every: 50
num_workers: 0
