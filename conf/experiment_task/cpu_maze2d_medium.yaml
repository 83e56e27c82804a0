# @package experiment
# Maze2D medium at cpu scale (merged over conf/experiment/cpu.yaml when task=maze2d_medium):
# the upper level is the KeyTransformer (width 128, 4 layers), predicts x0 (not eps), sees
# Fourier features of start and goal, and trains 10000 steps at lr 1e-3.  Chosen on held-out
# medium windows (results/cpu/README.md, "The transformer upper level"; docs/maze2d.md):
# waypoint sets with a waypoint in a wall 5.3 % at 10k steps (the data's own 3.2 %), against
# the key MLP's 13.0 % at 40k (x0 + Fourier) and 93 % with eps.  The lower levels keep
# cpu.yaml's schedule.
upper:
  steps: 10000
  lr: 1.0e-3
  prediction: x0
  cond_freqs: 4
  net: {kind: key_transformer, width: 128, n_layers: 4, hidden: null, n_blocks: null}
