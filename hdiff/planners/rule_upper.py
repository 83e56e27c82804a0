"""An upper level without a network: key states from a rule of the task.

``upper_run=graph`` gives KeyCond, hgpmp and gp_mean the task's rule keys
(:meth:`hdiff.tasks.base.Task.rule_keys`; Maze2D: waypoints along the shortest
free-cell path) in place of the learned upper level, with the same interface
(:meth:`sample`, :attr:`calibration`), so the lower levels cannot tell them apart.  Its
K_y is calibrated like a learned one's: the rule's measured errors against held-out
windows' true keys (:func:`hdiff.pipeline.upper_report.rule_upper`); the calibration
travels in the lower level's model file, in its upper-level reference.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from torch import nn

#: the ``upper_run`` values that name a rule instead of a run
RULES = ("graph",)


def is_rule(upper_run: Any) -> bool:
    return str(upper_run) in RULES


class RuleUpper(nn.Module):
    """The rule ``rule`` of ``task`` as an upper level (see the module docstring)."""

    name = "rule"

    def __init__(self, task, rule: str, calibration: dict[str, Any] | None = None):
        super().__init__()
        if rule not in RULES:
            raise ValueError(f"unknown key rule {rule!r}; the rules are {', '.join(RULES)}")
        self.task, self.rule = task, rule
        self.config: dict[str, Any] = {"task": {"name": task.cfg.name},
                                       "calibration": calibration}
        self.diffusion = None   # no chain: planner.upper_steps does not apply

    @property
    def calibration(self) -> dict[str, Any] | None:
        return self.config.get("calibration")

    def sample(self, upper_cond: np.ndarray, generator: torch.Generator | None = None,
               sample_steps: int | None = None, eta: float = 1.0) -> np.ndarray:
        """The rule's targets (B, *target shape) in world units; deterministic, so
        ``generator``, ``sample_steps`` and ``eta`` do not apply."""
        return self.task.rule_keys(self.rule, np.asarray(upper_cond))

    def reference(self) -> dict[str, Any]:
        """What a lower level's model file records of it (see :mod:`checkpoints`)."""
        return {"run_id": self.rule, "model": "", "calibration": self.calibration}
