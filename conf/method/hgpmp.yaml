# Hierarchical GPMP (ours): lower level under N(xi, K) from the GP posterior given the keys.
kind: hgpmp
prediction: eps       # ε: every plan is ξ + K^{1/2}(...), inside the prior's support by
                      # construction; x0 lets the net leave it (cpu scale: 0/100 on umaze)
inpaint: false         # start/goal enter as tight soft observations of the prior
perturb: true          # (dC, dY) perturbation of the training keys (Alg. 2)
key_cond: true         # ablation: false drops the key features from the denoiser
structured_noise: true # ablation: false corrupts with N(0, I) (conditioning only)
ky_scale: 1.0          # multiplies the task's key-state variances K_y
gp:
  model: constant_velocity   # or constant_acceleration
  qc: auto                   # auto: closed-form ML estimate from the data; or a number
  qc_scale: 1.0
  start_cov: 100.0           # K0 in world units (the start is observed anyway)
