"""The data itself (a ceiling, not a method): each evaluation task's own held-out window,
scored as a plan under the same rule as every planner's.

An evaluation task is a held-out window of the task's data (its start, its end as the
goal; ``conditions["reference"]``), so the window is one trajectory the data's own
controller drove from that start to that goal within H steps.  Under the strict
no-penetration rule it does not always succeed (the ball grazes walls), which makes this
row the ceiling a planner that imitates the data can reach.  Nothing is learned; it runs,
logs and sweeps like any planner (``method=data``), closed loop included.
"""

from __future__ import annotations

import torch

from hdiff.planners.base import LowerPlanner
from hdiff.planners.registry import register_planner


@register_planner("data")
class DataWindows(LowerPlanner):
    trainable = False

    def reverse(self, prior, keys, conditions, mask, values, generator, return_chain,
                sample_steps=None, eta=0.0, start_step=None):
        """The normalised reference windows; the 'chain' is that single state."""
        if "reference" not in conditions:
            raise ValueError(f"method=data plans each task's held-out window, but task "
                             f"{self.task.name} gives none (conditions['reference']); use it "
                             "on Maze2D.")
        ref = torch.as_tensor(conditions["reference"], dtype=torch.float32, device=self.device)
        x = self.normalizer(ref)
        return x, (x[None] if return_chain else None)
