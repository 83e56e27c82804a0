"""Hierarchical GPMP (ours): the lower level diffuses under N(ξ, K) from the GP posterior.

(ξ, K) = GP posterior of a constant-velocity prior given the key states (Y, C, K_y)
(eqs. 8–9), built in the normaliser's coordinates (K → D K D); training uses the
Mahalanobis loss (eq. 16) with perturbed keys (Alg. 2), sampling starts at N(ξ, K) and
steps with N(μ_θ, β̃ K) (Alg. 3).  K_y is the upper level's measured error
(``calibrated_ky``).  ``mse_weight`` (default 1) adds λ‖τ̂0 − τ0‖² in normalised data
space to eq. (16): the Mahalanobis norm charges a constant offset about 1e-4 of what it
charges white noise, so low-frequency errors, the ones that decide collisions, are nearly
free, and under eq. (16) alone the network does not move off ξ (README, results).
Ablation switches in ``conf/method/hgpmp.yaml``:
``structured_noise: false`` corrupts with N(0, I) instead (conditioning only);
``key_cond: false`` drops the key features from the denoiser.
"""

from __future__ import annotations

import numpy as np
import torch

from hdiff.gp import GPPrior, condition_batch
from hdiff.planners.base import LowerPlanner
from hdiff.planners.registry import register_planner

MOTION_MODELS = {"constant_velocity": GPPrior.constant_velocity,
                 "constant_acceleration": GPPrior.constant_acceleration}
#: ``method.residual`` values with a residual output (``false``: the denoiser predicts τ0)
RESIDUALS = ("data", "projected")


@register_planner("hgpmp")
class HierarchicalGPMP(LowerPlanner):
    needs_upper = True

    def __init__(self, config):
        residual = config["method"].get("residual", "data")
        if residual not in (*RESIDUALS, True, False):
            raise ValueError(f"method.residual={residual!r}; choose one of "
                             f"{[*RESIDUALS, False]}.")
        #: "data", "projected" or None (``true``, as in models saved before, means "data")
        self.residual = None if residual is False else ("data" if residual is True else residual)
        super().__init__(config)
        gp = config["method"]["gp"]
        if gp["model"] not in MOTION_MODELS:
            raise ValueError(f"unknown GP motion model {gp['model']!r}; choose one of "
                             f"{sorted(MOTION_MODELS)}.")
        build = MOTION_MODELS[gp["model"]]
        task = self.task
        world = build(task.horizon, task.dof, task.dt, qc=config["stats"]["qc"],
                      start_cov=gp["start_cov"])
        a = self.normalizer.scale.double().numpy()
        b = self.normalizer.shift.double().numpy()
        if a.size > world.d or a.size % task.dof:
            raise ValueError(f"the {gp['model']} prior has state dims {world.d} but the task's "
                             f"trajectory has {a.size}; it must hold whole derivative orders.")
        self.keep = a.size  # trajectory dims; the prior's further orders are marginalised
        rest = (world.d - a.size) // task.dof
        a = np.concatenate([a] + [a[: task.dof]] * rest)
        b = np.concatenate([b, np.zeros(rest * task.dof)])
        self.base_prior = world.affine(a, b)
        self._k0: torch.Tensor | None = None

    def uses_key_features(self) -> bool:
        return bool(self.config["method"].get("key_cond", True))

    def output_channels(self, d: int) -> int:
        """Under ε-prediction the denoiser predicts the white noise z of the full GP state
        (orders·dof per step), of which K^{1/2} z restricted to the diffused dims is the
        corruption; marginalised orders are thus handled exactly."""
        m = self.config["method"]
        if m.get("prediction") != "eps" or not m.get("structured_noise", True):
            return d
        orders = {"constant_velocity": 2, "constant_acceleration": 3}[m["gp"]["model"]]
        return orders * self.task.dof

    def residual_output(self) -> bool:
        m = self.config["method"]
        return (m.get("prediction") == "x0" and self.residual is not None
                and bool(m.get("structured_noise", True)))

    def output_map(self, prior, keys):
        """x0-prediction with ``residual`` (the output layer starts at zero, so an untrained
        network plans ξ): ``data``: τ̂0 = ξ + r; ``projected``: τ̂0 = ξ + (r − K₀Hᵀ S⁻¹ H r),
        S = H K₀ Hᵀ + K_y, i.e. r conditioned on zero at the key states under the
        unconditioned prior K₀ (eq. 8 with r as the prior mean), which equals K K₀⁻¹ r for
        the posterior K of eq. (9): r keeps its shape away from the keys and vanishes at
        them, within K_y."""
        if prior is None or not self.residual_output():
            return None
        xi = prior.mean
        if self.residual == "data":
            return lambda r: r + xi.to(r)
        project = self._key_projection(keys)
        return lambda r: xi.to(r) + r - project(r)

    def _key_projection(self, keys):
        """r ↦ K₀Hᵀ S⁻¹ H r for each plan's key times and K_y (see :meth:`output_map`)."""
        k0 = self._prior_cov()
        h, keep = self.task.horizon, self.keep
        dims = torch.as_tensor([d for d in self.task.key_dims if d < keep])
        times = keys["times"].cpu()
        idx = (times[:, :, None] * keep + dims[None, None]).reshape(len(times), -1)
        var = keys["var"][..., : len(dims)].reshape(len(times), -1).double()
        var = torch.where(torch.isfinite(var), var, torch.full_like(var, 1e12))
        gain = k0[:, idx].permute(1, 0, 2)                           # (B, H·keep, m)
        s = k0[idx[:, :, None], idx[:, None, :]] + torch.diag_embed(var)
        factor = torch.linalg.cholesky(s)

        def project(r: torch.Tensor) -> torch.Tensor:
            flat = r.reshape(len(r), h * keep).double()
            hr = flat.gather(1, idx.to(r.device)).unsqueeze(-1)
            sol = torch.cholesky_solve(hr, factor.to(r.device))
            return (gain.to(r.device) @ sol).reshape(r.shape).to(r.dtype)

        return project

    def _prior_cov(self) -> torch.Tensor:
        """K₀ of the unconditioned prior over the diffused dims, dense (H·keep)², float64."""
        if self._k0 is None:
            full = self.base_prior.dense_covariance()
            d = self.base_prior.d
            idx = (torch.arange(self.task.horizon)[:, None] * d
                   + torch.arange(self.keep)[None]).reshape(-1)
            self._k0 = full[idx][:, idx]
        return self._k0

    def make_prior(self, keys):
        if not self.config["method"].get("structured_noise", True):
            return None
        batch = condition_batch(self.base_prior, keys["times"].cpu(),
                                keys["values"].detach().double().cpu(), keys["var"],
                                dims=self.task.key_dims)
        if self.keep < self.base_prior.d:
            return batch.map(lambda p: p.positions(self.keep))
        return batch
