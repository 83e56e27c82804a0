"""Planners as LightningModules: Diffuser, Diffuser + KeyCond, EDMP, hierarchical GPMP,
the learning-free GP mean, the data's own windows as a ceiling row (lower levels,
registered by ``method.kind``) and the shared upper level."""

from hdiff.planners import (  # noqa: F401  (registration)
    data_windows,
    diffuser,
    edmp,
    gp_mean,
    hgpmp,
    keycond,
)
from hdiff.planners.base import LowerPlanner
from hdiff.planners.registry import PLANNERS, planner_class, register_planner
from hdiff.planners.upper import UpperPlanner

__all__ = ["PLANNERS", "LowerPlanner", "UpperPlanner", "planner_class", "register_planner"]
