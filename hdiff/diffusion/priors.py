"""The prior interface the diffusion needs, and its isotropic case ξ = 0, K = I.

A prior is any object with
  ``mean``                 ξ, broadcastable to (B, H, d)
  ``noise_dim``            width of the white noise that ``scale_noise`` consumes
  ``scale_noise(z)``       K^{1/2} z for white z (B, H, noise_dim) → (B, H, d)
  ``sample_noise(n, gen)`` n draws of N(0, K)
  ``mahalanobis(v)``       vᵀ K⁻¹ v per sample, differentiable
  ``mean_precision``       tr(K⁻¹)/(H d) (scalar or per sample), the loss normaliser
:class:`hdiff.gp.GPPrior`, :class:`hdiff.gp.PositionsView` and
:class:`hdiff.gp.PriorBatch` all qualify.
"""

from __future__ import annotations

import torch


class IsotropicPrior:
    """N(0, I): with it, structured diffusion is exactly DDPM."""

    mean_precision = 1.0

    def __init__(self, horizon: int, d: int):
        self.horizon, self.d, self.noise_dim = horizon, d, d
        self.mean = torch.zeros(horizon, d, dtype=torch.float64)

    def scale_noise(self, z: torch.Tensor) -> torch.Tensor:
        return z

    def sample_noise(self, n: int, generator: torch.Generator | None = None) -> torch.Tensor:
        return torch.randn((n, self.horizon, self.d), generator=generator, dtype=torch.float64)

    def mahalanobis(self, v: torch.Tensor) -> torch.Tensor:
        return v.to(torch.float64).pow(2).sum(dim=(-2, -1))
