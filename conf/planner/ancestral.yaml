# How evaluations sample the lower level (hdiff-train's final evaluation, hdiff-eval).
sample_steps: null        # null: the full ancestral chain; k: structured DDIM, k denoiser calls
eta: 0.0                  # DDIM noise scale (0: deterministic; 1 with all steps: ancestral)
start_step: null          # with sample_steps: start at N(xi, (1 - abar_i0) K) (hgpmp's truncated chain)
