# Maze2D large (D4RL layout, gymnasium-robotics PointMaze physics); see docs/maze2d.md
kind: maze2d
name: maze2d_large
maze: large
horizon: 384               # Diffuser's horizon for this maze
n_waypoints: 8             # key states between start and goal, at fixed evenly spaced times
                           # (8: about 43 steps apart); 16 (23 steps apart, ablation=waypoints_16)
                           # raise gp_mean by 5-9 points but hgpmp by 0-2 (seeds 0-1; results/cpu/README.md,
                           # "Large at 16 waypoints ..."), at 1.6-1.8x the upper level's wall time
diffusion_steps: 256       # Diffuser's number of diffusion steps for this maze
key_var:                   # diagonal of K_y (world units^2, (units/s)^2)
  start_var: 1.0e-4        # start state, all four dims
  waypoint_pos_var: 1.0e-2
  waypoint_vel_var: 2.5e-1
  goal_pos_var: 1.0e-4     # goal position (its velocity is unobserved)
perturb:                   # (dC, dY) of Alg. 2 on the waypoints during lower-level training
  time_jitter: 0           # integer shift U{-j..j} steps; 0: C is fixed by design (Sec. V-A)
  pos_std: 0.05            # world units
  vel_std: 0.2             # units/s
datagen:                   # hdiff-datagen task=maze2d_large [n_steps=...] [seed=0] [data_dir=data]
  n_steps: 1000000
  n_chunks: 16             # independent chunks, chunk c seeded by (seed, c)
  workers: null            # processes; null = all cores (the result does not depend on it)
  p_gain: 10.0
  d_gain: -1.0
  action_noise: 0.5
  waypoint_threshold: 0.1
  waypoint_jitter: 0.1
  goal_noise: 0.25
dataset:
  source: generated        # generated (hdiff-datagen) | minari (an official Minari dataset)
  seed: 0                  # which stream: hdiff/maze2d-large-seed<seed>-n<n_steps>-v0
  n_steps: null            # null: the datagen.n_steps one if present, else the only size
  minari_id: D4RL/pointmaze/large-v2   # used when source: minari
  val_fraction: 0.05       # the last 5% of every continuous segment
eval:
  n_tasks: 100
  seed: 3000               # held-out stream seed, never used for training data
  stream_factor: 3         # held-out stream length = stream_factor * n_tasks * horizon steps
  min_distance: 1.0        # minimum start-goal distance of an evaluation task
  goal_tolerance: 0.5
  collision_tolerance: 0.0 # allowed wall penetration of the ball (radius 0.1)
  closed_loop: false       # also track plans in MuJoCo (closed-loop success, D4RL score)
smoke_datagen:             # generate_dataset overrides when experiment=smoke finds no data
  n_steps: 20000
  workers: 1
