"""Diffuser (Janner et al.): isotropic DDPM, start and goal imposed by inpainting."""

from hdiff.planners.base import LowerPlanner
from hdiff.planners.registry import register_planner


@register_planner("diffuser")
class Diffuser(LowerPlanner):
    """All hooks at their defaults: N(0, I), no key features, no guidance."""
