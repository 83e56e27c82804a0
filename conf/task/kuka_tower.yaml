# KUKA towers: Diffuser's three 4-block tasks in 3 stages, each stage planned from the
# state pybullet left (docs/kuka_tower.md).  The settings below match conf/task/kuka_stack.yaml
# except where marked.  Build the data with
#   hdiff-datagen task=kuka_tower [n_demos=2400] [seed=0] [data_dir=data] [workers=2]
kind: kuka_tower
name: kuka_tower
towers:             # (tower task) which tasks the evaluation builds, eval.n_tasks episodes each
  kinds: [conditional, unconditional, rearrangement]
horizon: 128
dt: 0.05            # seconds per trajectory step (demo time; the GP step)
n_blocks: 4
n_bins: 10          # timing bins -> C(10,2) = 45 (grasp, release) pairs
val_fraction: 0.05  # the last 5% of demos form split=val
key_states:
  # diagonal K_y of [initial, grasp, release] joint states (rad^2); 3 scalars or 3 x 7
  key_var: [1.0e-6, 1.0e-3, 1.0e-3]   # the fixed K_y (ablation=fixed_ky); by default the
                                     # upper level's calibration replaces grasp/release
  min_var: 1.0e-6   # rad^2, calibrated K_y of the IK keys (their value error is zero)
  # bins used when predicted flags hold no grasp/release pair (the data's modal bins)
  default_bins: [2, 7]
  flag_threshold: 0.5
perturb:            # Alg. 2 (dC, dY)
  timing: none      # with a calibration: none, or calibrated (dC from the upper level's bin
                    # errors); none because flags follow the key times (docs/kuka.md)
  # without a calibration (ablation=fixed_ky):
  shift_prob: 0.3   # per key (grasp, release): probability of a timing shift
  max_shift: 1      # whole bins
  value_std: 0.02   # rad, Gaussian noise on grasp/release joint values
eval:
  n_tasks: 100      # episodes per tower task (300 in all, 900 stage plans)
  seed: 12345
  grasp_tol: 0.025  # m, tool to grasp point at the first 0->1 flag
  place_tol: 0.025  # m, tool to stacking point at the first 1->0 flag
cost:
  softmin_temp: 0.01  # m, temperature of the soft minimum over time (EDMP cost)
datagen:
  n_demos: 2400    # (tower task) stage demos: 800 episodes x 3 stages
  workers: null               # null = all cores
  substeps: 8                 # physics steps per trajectory step (160 Hz)
  settle_steps: 60            # physics steps after the last step before the stack check
  ring_radius: [0.5, 0.7]     # m, block distance from the base
  max_azimuth: 2.6            # rad, blocks within +-max_azimuth around the base
  min_block_dist: 0.12        # m, between block centres
  prestack_prob: 0.25         # unused here: each tower task fixes its start (goals.py)
  q0_halfwidth: [2.5, 0.5, 0.8, 0.6, 1.0, 0.6, 1.5]  # rad, start = rest pose +- U(halfwidth)
  q0_min_height: 0.25         # m, lowest start tool height
  grasp_gap: 0.01             # m, tool above the block top at grasp (and at release)
  attach_tol: ${..eval.grasp_tol}  # m, replay attaches a block only this close to its grasp point
  approach_height: [0.06, 0.12]  # m, pre-grasp / retreat height above the key points
  lift_height: [0.12, 0.2]       # m, lift / pre-place height above the key points
  short_segment: [6, 10]      # steps of descend, lift, place and retreat segments
  slack: [0, 12]              # extra steps added to approach and transport
  v_max: 2.5                  # rad/s, peak joint speed of approach and transport
  ik_tol: 0.005               # m, largest accepted IK position error
  grasp_bins: [1, 6]          # allowed grasp bins
  moved_tol: 0.01             # m, other blocks may move at most this much
  heuristic_prob: 0.5         # unused here: targets follow each episode's goal
diffusion_steps: 64   # reverse steps of the lower level (and Diffuser-style baselines)
smoke_datagen: {n_demos: 12, workers: 1}   # 4 episodes   # experiment=smoke generates this when data is missing
