# Diffuser + KeyCond: Diffuser whose denoiser also sees MLP features of (Y, C).
kind: diffuser_keycond
prediction: x0
inpaint: true
perturb: true          # (dC, dY) perturbation of the training keys (Alg. 2)
calibrated_ky: true    # dY from the upper level's measured errors (false: conf/task values)
ky_reference: nearest  # K_y against the nearest demonstrated key set; truth: the window's own keys (docs/maze2d.md; KUKA: truth)
ky_estimator: median   # the Gaussian fitting the errors' bulk, (median|e|/0.674)^2; mean_square (KUKA) (docs/maze2d.md)
ky_scale: 1.0
