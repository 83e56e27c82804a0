"""Positions-only view of a [pos, vel, …] GP: velocities (and higher orders) marginalised.

The marginal precision of positions is the Schur complement
    K_pos⁻¹ = Λ_pp − Λ_pr Λ_rr⁻¹ Λ_rp      (r = the marginalised dims),
which is dense, so it is never formed.  Instead
    vᵀ K_pos⁻¹ v = min_w [v; w]ᵀ Λ [v; w],   w* = −Λ_rr⁻¹ Λ_rp v,
where Λ_rr is block tridiagonal (one banded solve).  Evaluating the full quadratic at a
detached w* gives the exact value and, by the envelope theorem, the exact gradient
2 K_pos⁻¹ v.
"""

from __future__ import annotations

import numpy as np
import torch

from hdiff.gp import banded
from hdiff.gp.prior import GPPrior


class PositionsView:
    """N(ξ_pos, K_pos) over the leading ``keep`` state dims of a :class:`GPPrior`
    (default ``dof``: positions; ``2·dof`` keeps [pos, vel] of a constant-acceleration
    prior)."""

    def __init__(self, prior: GPPrior, keep: int | None = None):
        keep = prior.dof if keep is None else int(keep)
        if prior.d == prior.dof or not 0 < keep < prior.d or keep % prior.dof:
            raise ValueError("positions() needs a prior whose state stacks derivative orders "
                             "[pos, vel, ...] (build it with constant_velocity/acceleration) "
                             f"and keeps a whole number of orders; got keep={keep}, "
                             f"dof={prior.dof}, d={prior.d}.")
        self.full = prior
        self.horizon, self.d = prior.horizon, keep
        self.noise_dim = prior.d
        self._chol_rest: np.ndarray | None = None

    @property
    def key(self):
        return (self.full.key, "marginal", self.d)

    @property
    def mean(self) -> torch.Tensor:
        return self.full.mean[..., : self.d]

    @property
    def mean_precision(self) -> float:
        """tr(Λ_pp)/(H·keep), the kept dims' analogue of :attr:`GPPrior.mean_precision`."""
        diag, _ = self.full._blocks()
        pos = diag[:, : self.d, : self.d]
        return float(np.trace(pos, axis1=1, axis2=2).sum() / (self.horizon * self.d))

    def dense_covariance(self) -> torch.Tensor:
        full = self.full.dense_covariance()
        idx = (np.arange(self.horizon)[:, None] * self.full.d + np.arange(self.d)).ravel()
        return full[np.ix_(idx, idx)]

    def sample(self, n: int, generator: torch.Generator | None = None) -> torch.Tensor:
        return self.full.sample(n, generator)[..., : self.d]

    def sample_noise(self, n: int, generator: torch.Generator | None = None) -> torch.Tensor:
        return self.full.sample_noise(n, generator)[..., : self.d]

    def scale_noise(self, z: torch.Tensor) -> torch.Tensor:
        """K_pos^{1/2}-distributed noise from white z of shape (B, H, d_full)."""
        return self.full.scale_noise(z)[..., : self.d]

    def _rest_chol(self) -> np.ndarray:
        if self._chol_rest is None:
            diag, sub = self.full._blocks()
            r = slice(self.d, None)
            self._chol_rest = banded.factor(banded.lower_band(diag[:, r, r], sub[:, r, r]),
                                            what="velocity-block precision")
        return self._chol_rest

    def complete(self, v: torch.Tensor) -> torch.Tensor:
        """[v; w*(v)]: the full state whose Λ-quadratic equals vᵀ K_pos⁻¹ v (w* detached)."""
        h, dp, df = self.horizon, self.d, self.full.d
        vv = v.detach().to(torch.float64).cpu().numpy()
        x = np.zeros(vv.shape[:-1] + (df,))
        x[..., :dp] = vv
        rhs = -self.full.precision_matvec(x)[..., dp:]
        flat = rhs.reshape(-1, h * (df - dp)).T
        w = banded.solve(self._rest_chol(), flat).T.reshape(rhs.shape)
        w_t = torch.from_numpy(w).to(device=v.device)
        return torch.cat([v.to(torch.float64), w_t], dim=-1)

    def mahalanobis(self, v: torch.Tensor) -> torch.Tensor:
        """vᵀ K_pos⁻¹ v for v of shape (..., H, dof); exact value and gradient."""
        return self.full.mahalanobis(self.complete(v))

    def affine(self, scale, shift) -> PositionsView:
        """Affine map of the kept dims; the marginalised orders scale like positions and
        are not shifted."""
        a = np.broadcast_to(np.asarray(scale, dtype=np.float64), (self.d,))
        b = np.broadcast_to(np.asarray(shift, dtype=np.float64), (self.d,))
        dof, rest = self.full.dof, (self.full.d - self.d) // self.full.dof
        full_a = np.concatenate([a] + [a[:dof]] * rest)
        full_b = np.concatenate([b, np.zeros(rest * dof)])
        return PositionsView(self.full.affine(full_a, full_b), self.d)
