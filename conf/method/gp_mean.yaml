# GP mean (learning-free reference): plans tau = xi, the GP posterior mean through the upper
# level's key states, with hgpmp's prior and K_y; no lower-level network, nothing to train.
kind: gp_mean
prediction: x0         # unused (no network); kept so the config validates like hgpmp's
inpaint: false
structured_noise: true
calibrated_ky: true    # K_y = the upper level's measured errors (false: conf/task key_var)
ky_reference: nearest  # K_y against the nearest demonstrated key set; truth: the window's own keys (docs/maze2d.md; KUKA: truth)
ky_estimator: median   # the Gaussian fitting the errors' bulk, (median|e|/0.674)^2; mean_square (KUKA) (docs/maze2d.md)
ky_scale: 1.0
gp:
  model: constant_velocity
  qc: auto
  qc_scale: 1.0
  start_cov: 100.0
