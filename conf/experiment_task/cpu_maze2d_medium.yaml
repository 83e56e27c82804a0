# @package experiment
# Maze2D medium at cpu scale (merged over conf/experiment/cpu.yaml when task=maze2d_medium): the
# upper level predicts x0 (not eps), sees Fourier features of start and goal, and trains
# 40000 steps at lr 1e-3.  Chosen on 500 held-out medium windows (results/cpu/README.md,
# "Upper level"): after 10k steps, waypoint sets with a waypoint in a wall were 82% (eps,
# lr 1e-3), 22% (x0) and 19% (x0 + Fourier features); x0 + Fourier reached 12.5% at 20k.
# The lower levels keep cpu.yaml's schedule.
upper:
  steps: 40000
  lr: 1.0e-3
  prediction: x0
  cond_freqs: 4
