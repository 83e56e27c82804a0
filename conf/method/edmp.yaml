# EDMP: Diffuser plus cost guidance in the last `steps` reverse steps.
kind: edmp
prediction: x0
inpaint: true          # keeps the endpoints fixed after each guided step
guidance:
  scale: 0.1           # step size on the (normalised) posterior mean
  steps: 16            # guide while the reverse step index i <= steps
  max_grad_norm: 5.0   # per-plan gradient-norm clip
