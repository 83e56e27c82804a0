# @package experiment
# Maze2D large at cpu scale (merged over conf/experiment/cpu.yaml when task=maze2d_large):
# the upper level is the KeyTransformer (width 128, 8 layers), predicts x0 (not eps), sees
# Fourier features of start and goal, and trains 40000 steps at lr 1e-3.  The 4-layer
# transformer was chosen first on held-out large windows
# (results/cpu/upper_level/large_transformer.csv, docs/maze2d.md): waypoint sets with a
# waypoint in a wall 36.5 / 27.0 / 18.3 % at 5k / 10k / 20k steps (the data's own 1.6 %),
# against the key MLP's 46.9 % at 60k; in the full pipeline 19.0 % at 20k and 13.3 % at 40k
# (mean of seeds 0-2, 1000 windows x 4 samples; results/cpu/README.md, "40k steps as large's
# default").  Its 40k steps took 105-135 min here at one thread beside other jobs.
# A cosine decay of the rate (ablation=upper_cosine_lr: 13.9 % at 40k) and lr 2e-3 (15.9 %
# at 20k) did not replace steps (results/cpu/README.md, "The large upper level's learning
# rate").  One 80k-step run with its held-out curve (experiment.upper.report.every) stays
# at 11.4-13.1 % past 40k (12.3 % at 80k) (results/cpu/README.md, "Large's upper level to 80k steps"):
# past 40k the 4-layer net learns slowly.  `ablation=upper_steps_20k` halves the budget.
# Twice the depth, 8 layers, is the default since 2026-12-22: 11.1 % at 20k steps in the pilot
# loop (4 layers 18.3 %; docs/maze2d.md, "Depth, not width"); in the pipeline 10.6 % at 20k
# (seeds 0-2, results/cpu/upper_deep_large/) and 7.0 / 7.7 / 7.5 % at 40k (7.4 % mean,
# extend_upper=true from the 20k runs; results/cpu/upper_deep_large_40k/), the first large
# upper level under issue 19's 10 % target, with gp_mean / hgpmp on the test tasks at 40k
# above the 4-layer net's 77.0 / 76.0 (results/cpu/README.md, "The 8-layer net at 40k
# steps").  It costs about 2x the 4-layer net per step: 40k steps are about 110 min alone
# at 2 threads here.  The 4-layer net of the Table I rows before that date is
# `ablation=upper_4_layers`.
# The lower levels keep cpu.yaml's schedule.
upper:
  steps: 40000
  lr: 1.0e-3
  prediction: x0
  cond_freqs: 4
  net: {kind: key_transformer, width: 128, n_layers: 8, hidden: null, n_blocks: null}
