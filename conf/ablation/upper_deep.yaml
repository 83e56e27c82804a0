# @package _global_
# The upper level's key transformer with 8 layers instead of 4, width and all else kept
# (issue 19, item 2: the network the upper level needs on large, whose 4-layer transformer
# stays at 11.4-13.1 % of held-out sets with a waypoint in a wall from 40k to 80k steps).
# Measured in the upper-level pilot loop (hdiff-bench upper_level, large,
# seed 0, 500 held-out windows x 2; results/cpu/upper_level/large_transformer_l8.csv,
# docs/maze2d.md, "Depth, not width"): 25.7 / 16.1 / 11.1 % at 5k / 10k / 20k steps against
# the 4-layer net's 36.5 / 27.0 / 18.3 %; in the pipeline (large, seed 0, 1000 windows x 4)
# 17.7 / 11.0 % at 10k / 20k steps against 27.6 / 19.3 % (13.0 % at 40k; seed 1: 10.1 % at 20k),
# with gp_mean / hgpmp 77.3 / 74.7 on the test tasks over seeds 0-2 against 77.0 / 76.0
# (results/cpu/upper_deep_large/, 20k steps via experiment.upper.steps=20000; seed 2 10.7 %);
# at 40k (extend_upper=true from the 20k runs; seeds 0-2, results/cpu/upper_deep_large_40k/)
# 7.4 % in a wall and gp_mean / hgpmp 85.0 / 84.0: large's default since 2026-12-22, so on
# large this ablation is the default's config (its runs are Table I's large rows).  It
# costs about 2x the 4-layer net per step.  On medium it deepens the 4-layer default; on
# umaze it replaces the eps key MLP.
ablation_name: upper_deep
experiment:
  upper:
    net: {kind: key_transformer, width: 128, n_layers: 8, hidden: null, n_blocks: null}
