"""GP mean (learning-free reference): plan τ = ξ, the GP posterior mean given the upper
level's key states (eq. 8), with hgpmp's prior and K_y and no lower-level network.

It trains nothing, but evaluates, logs and sweeps like any planner, so every table shows
what hgpmp's network adds over its own prior.
"""

from __future__ import annotations

import torch

from hdiff.planners.hgpmp import HierarchicalGPMP
from hdiff.planners.registry import register_planner


@register_planner("gp_mean")
class GPMean(HierarchicalGPMP):
    trainable = False

    def uses_key_features(self) -> bool:
        return False

    def reverse(self, prior, keys, conditions, mask, values, generator, return_chain,
                sample_steps=None, eta=0.0, start_step=None):
        """ξ itself; the 'chain' is the single state ξ."""
        if prior is None:
            raise ValueError("gp_mean plans the GP posterior mean and needs key states; "
                             "keep method.structured_noise=true.")
        xi = prior.mean.to(dtype=torch.float32, device=self.device).expand(
            mask.shape[0], *prior.mean.shape[-2:])
        return xi, (xi[None] if return_chain else None)
