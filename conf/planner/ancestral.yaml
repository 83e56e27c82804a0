# How evaluations sample the two levels (hdiff-train's final evaluation, hdiff-eval).
sample_steps: null        # null: the full ancestral chain; k: structured DDIM, k denoiser calls
eta: 0.0                  # DDIM noise scale (0: deterministic; 1 with all steps: ancestral)
start_step: null          # with sample_steps: start at N(xi, (1 - abar_i0) K) (hgpmp's truncated chain)
upper_steps: null         # null: the upper level's full ancestral chain; k: DDIM, k calls of its denoiser
upper_eta: 1.0            # the upper level's DDIM noise scale (1: ancestral on the strided steps;
                          # 0 puts twice as many Maze2D waypoints in walls: results/cpu/README.md)
select_n: null           # N: keep the best of N candidates per task (hdiff/pipeline/selection.py); its own row
