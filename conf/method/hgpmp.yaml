# Hierarchical GPMP (ours): lower level under N(xi, K) from the GP posterior given the keys.
kind: hgpmp
prediction: x0        # x0 of the residual τ0 − ξ (see residual); eps is available too
residual: data        # τ0 − ξ (data) or its key-projected form (projected, KUKA; ablation: residual_projected): refines ξ; false: τ0
inpaint: false         # start/goal enter as tight soft observations of the prior (ablation: inpaint_endpoints)
perturb: true          # (dC, dY) perturbation of the training keys (Alg. 2); upper: the upper level's samples
key_cond: true         # ablation: false drops the key features from the denoiser
structured_noise: true # ablation: false corrupts with N(0, I) (conditioning only)
calibrated_ky: true    # K_y and dY from the upper level's measured errors (false: conf/task values)
ky_reference: nearest  # K_y against the nearest demonstrated key set; truth: the window's own keys (docs/maze2d.md; KUKA: truth)
ky_estimator: median   # the Gaussian fitting the errors' bulk, (median|e|/0.674)^2; mean_square (KUKA) (docs/maze2d.md)
mse_weight: 1.0        # adds lambda * MSE(x0_hat, x0) to eq. (16); 0: eq. (16) alone (ablations: mahalanobis_only, mse_x0.1, mse_x0.01)
ky_scale: 1.0          # multiplies the task's key-state variances K_y
gp:
  model: constant_velocity   # or constant_acceleration
  qc: auto                   # auto: closed-form ML estimate from the data; or a number
  qc_scale: 1.0
  start_cov: 100.0           # K0 in world units (the start is observed anyway)
