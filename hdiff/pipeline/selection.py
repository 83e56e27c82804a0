"""Selection at inference (``planner.select_n = N``): draw N candidates per task and keep
the one the task's exact check charges least (:meth:`hdiff.tasks.base.Task.selection_cost`;
Maze2D: the scorer's wall check).  "What Makes a Good Diffusion Planner" (Lu et al. 2025)
finds selection ahead of guidance; MPD keeps the best of its samples.

* A hierarchical planner whose lower level diffuses around a GP prior (hgpmp, gp_mean)
  selects among N upper-level key sets by their ξ, the GP posterior mean (eq. 8): all
  B·N key sets in one batched conditioning, no lower-level call; then it plans once per
  task with the chosen set.
* Every other planner (Diffuser, EDMP, and KeyCond, whose lower level has no prior)
  selects among N full plans: its lower level runs B·N times (KeyCond: each plan from its
  own key set).

Candidates are i.i.d., so a tie (several collision-free ones) goes to the first: a random
pick among the tied.  Candidate b·N + j is candidate j of task b.
"""

from __future__ import annotations

import numpy as np


def repeat(conditions: dict[str, np.ndarray], n: int) -> dict[str, np.ndarray]:
    """Every per-task array of ``conditions`` (first axis B) repeated ``n`` times, task-major."""
    b = len(conditions["upper_cond"])
    return {k: np.repeat(v, n, axis=0) if _per_task(v, b) else v for k, v in conditions.items()}


def take(arrays: dict[str, np.ndarray], index: np.ndarray, size: int) -> dict[str, np.ndarray]:
    """The rows ``index`` of every array whose first axis has ``size`` rows."""
    return {k: v[index] if _per_task(v, size) else v for k, v in arrays.items()}


def best(costs: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """(B,) the chosen candidate's flat index b·N + j and (B, N) the costs per task."""
    per_task = np.asarray(costs, dtype=np.float64).reshape(-1, n)
    return np.arange(len(per_task)) * n + per_task.argmin(axis=1), per_task


def check_select_n(select_n: int | None) -> int:
    """1 for ``None`` (off); the count itself when it is an integer >= 1."""
    if select_n is None:
        return 1
    if isinstance(select_n, bool) or not isinstance(select_n, int) or select_n < 1:
        raise ValueError(f"planner.select_n must be an integer >= 1 (candidates per task) or "
                         f"null (off), got {select_n!r}.")
    return select_n


def _per_task(value, b: int) -> bool:
    return isinstance(value, np.ndarray) and value.ndim >= 1 and len(value) == b
