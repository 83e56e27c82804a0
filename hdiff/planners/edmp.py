"""EDMP-style cost guidance (Saha et al.) on top of Diffuser.

During the last ``guide_steps`` reverse steps the posterior mean moves down the gradient
of the task's differentiable cost (Maze2D: wall penetration of states and midpoints;
KUKA: end-effector distance to the targets in the contact phases):

    μ ← μ − scale · clip(∇_μ cost(unnormalise(μ)), max_grad_norm)   (per sample),

and inpainting afterwards keeps the endpoints fixed.
"""

from __future__ import annotations

import torch

from hdiff.planners.base import LowerPlanner
from hdiff.planners.registry import register_planner


@register_planner("edmp")
class EDMP(LowerPlanner):
    """Diffuser's network, guided at inference: it reuses a finished Diffuser run's."""

    weights_of = "diffuser"
    inference_keys = ("guidance",)

    def make_guide(self, conditions):
        g = self.config["method"]["guidance"]
        scale, steps, max_norm = float(g["scale"]), int(g["steps"]), float(g["max_grad_norm"])
        cond = {k: torch.as_tensor(v, device=self.device) for k, v in conditions.items()
                if getattr(v, "dtype", None) is not None and v.dtype.kind in "biuf"}

        def guide(mean: torch.Tensor, step: int) -> torch.Tensor:
            if step > steps:
                return mean
            with torch.enable_grad():
                m = mean.detach().requires_grad_(True)
                world = self.normalizer.inverse(m)[..., : m.shape[-1] - self.extra]
                cost = self.task.cost(world, cond).sum()
                (grad,) = torch.autograd.grad(cost, m)
            norm = grad.flatten(1).norm(dim=1).clamp(min=1e-12).reshape(-1, 1, 1)
            grad = grad * (max_norm / norm).clamp(max=1.0)
            return mean - scale * grad

        return guide
