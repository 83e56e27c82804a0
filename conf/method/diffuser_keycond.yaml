# Diffuser + KeyCond: Diffuser whose denoiser also sees MLP features of (Y, C).
kind: diffuser_keycond
prediction: x0
inpaint: true
perturb: true          # (dC, dY) perturbation of the training keys (Alg. 2)
calibrated_ky: true    # dY from the upper level's measured errors (false: conf/task values)
ky_reference: truth    # K_y against the windows' true keys; nearest: against the nearest demonstrated key set (docs/maze2d.md)
ky_estimator: mean_square   # K_y from the errors' mean square; median: the Gaussian fitting their bulk (docs/maze2d.md)
ky_scale: 1.0
