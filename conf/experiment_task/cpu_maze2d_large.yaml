# @package experiment
# Maze2D large at cpu scale (merged over conf/experiment/cpu.yaml when task=maze2d_large):
# the upper level is the KeyTransformer (width 128, 4 layers), predicts x0 (not eps), sees
# Fourier features of start and goal, and trains 40000 steps at lr 1e-3.  Chosen on held-out
# large windows (results/cpu/upper_level/large_transformer.csv, docs/maze2d.md): waypoint
# sets with a waypoint in a wall 36.5 / 27.0 / 18.3 % at 5k / 10k / 20k steps (the data's own
# 1.6 %), against the key MLP's 46.9 % at 60k; in the full pipeline 19.0 % at 20k and 13.3 %
# at 40k (mean of seeds 0-2, 1000 windows x 4 samples; results/cpu/README.md, "40k steps as
# large's default").  40k steps took 105-135 min here at one thread beside other jobs.
# A cosine decay of the rate (ablation=upper_cosine_lr: 13.9 % at 40k) and lr 2e-3 (15.9 %
# at 20k) did not replace steps (results/cpu/README.md, "The large upper level's learning
# rate").  One 80k-step run with its held-out curve (experiment.upper.report.every) stays
# at 11.4-13.1 % past 40k (12.3 % at 80k) (results/cpu/README.md, "Large's upper level to 80k steps"):
# past 40k it learns slowly.  The old 20k budget is `ablation=upper_steps_20k`.
# Twice the depth (ablation=upper_deep, 8 layers) reached 11.1 % at 20k steps in the pilot
# loop (4 layers 18.3 %; docs/maze2d.md, "Depth, not width"), and 11.0 / 10.1 % at 20k in the
# pipeline (seeds 0 / 1 / 2: 10.6 % mean, results/cpu/upper_deep_large/), with gp_mean / hgpmp
# 77.3 / 74.7 on the test tasks against this default's 77.0 / 76.0; at 40k (extend_upper=true,
# seed 0 only, results/cpu/upper_deep_large_40k/) 7.0 % and 84 / 84: not in Table I until
# seeds 1 and 2 run at 40k.
# The lower levels keep cpu.yaml's schedule.
upper:
  steps: 40000
  lr: 1.0e-3
  prediction: x0
  cond_freqs: 4
  net: {kind: key_transformer, width: 128, n_layers: 4, hidden: null, n_blocks: null}
