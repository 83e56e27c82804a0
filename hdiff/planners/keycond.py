"""Diffuser + KeyCond: Diffuser whose denoiser also sees the key-state features of (Y, C).

In training (Y, C) are the perturbed ground truth (Alg. 2); at test time they come from
the upper level.  The corruption stays N(0, I): this isolates neural conditioning.
"""

from hdiff.planners.base import LowerPlanner
from hdiff.planners.registry import register_planner


@register_planner("diffuser_keycond")
class DiffuserKeyCond(LowerPlanner):
    needs_upper = True

    def uses_key_features(self) -> bool:
        return True
