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

from hdiff.gp import GPPrior, condition_batch
from hdiff.planners.base import LowerPlanner
from hdiff.planners.registry import register_planner

MOTION_MODELS = {"constant_velocity": GPPrior.constant_velocity,
                 "constant_acceleration": GPPrior.constant_acceleration}


@register_planner("hgpmp")
class HierarchicalGPMP(LowerPlanner):
    needs_upper = True

    def __init__(self, config):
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
        return (m.get("prediction") == "x0" and bool(m.get("residual", True))
                and bool(m.get("structured_noise", True)))

    def residual_base(self, prior):
        """``residual: true`` (x0-prediction): the denoiser predicts τ0 − ξ, so an untrained
        or uncertain network falls back on the GP posterior mean through the key states
        (its output layer starts at zero: the untrained planner plans ξ)."""
        if prior is None or not self.residual_output():
            return None
        return prior.mean

    def make_prior(self, keys):
        if not self.config["method"].get("structured_noise", True):
            return None
        batch = condition_batch(self.base_prior, keys["times"].cpu(),
                                keys["values"].detach().double().cpu(), keys["var"],
                                dims=self.task.key_dims)
        if self.keep < self.base_prior.d:
            return batch.map(lambda p: p.positions(self.keep))
        return batch
