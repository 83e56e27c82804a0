"""Maze2D: how plans fail, and what the network does against its own prior ξ.

From each final evaluation's ``plans.npz``, re-scored with the task's strict rule
(:mod:`hdiff.tasks.maze2d.metrics`: the last position within 0.5 of the goal, the swept
ball never inside a wall), every plan is exactly one of:

- *success*;
- *goal missed*: the last position farther than 0.5 from the goal (walls or not);
- *graze*: the goal reached, the ball at most :data:`GRAZE_DEPTH` into a wall, as deep as
  the MuJoCo ball's own soft contacts go in the data (the held-out windows scored as plans
  fail only this way, at most 0.038 / 0.036 / 0.029 deep on umaze / medium / large);
- *collision*: the goal reached, the ball deeper in a wall than that.

*Against ξ, same keys*: for a method whose plans carry the upper level's ``waypoints``,
the plans it wins (it succeeds, ξ fails) and loses (the reverse) against ``gp_mean``'s
plan of the same task with the same key set: the gp_mean job of the same task and seed,
used only when its waypoints are identical (the same upper level sampled with the same
seed).  This pairs every plan with the learning-free plan from the same keys, so what the
lower network adds is counted plan by plan instead of read off two success rates.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from analysis.paper import method_label, task_label
from analysis.runs import RunSet
from analysis.tables import MISSING, Table
from hdiff.tasks.maze2d.metrics import GOAL_TOLERANCE, max_penetration, maze_of

#: deepest wall contact counted as a graze (world units): the data's own contacts reach 0.038
GRAZE_DEPTH = 0.04
OUTCOMES = ("success", "goal_missed", "graze", "collision")
REFERENCE = "gp_mean"
COLUMNS = ["Task", "Method", "Seeds", "Success", "Goal missed", f"Graze (≤ {GRAZE_DEPTH})",
           f"Collision (> {GRAZE_DEPTH})", "Median depth in a wall",
           "Against ξ, same keys: won / lost", "Per seed (won / lost)"]


def outcomes(plans: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    """(B,) bool per outcome of :data:`OUTCOMES` (exactly one per plan), and ``depth``
    (B,): each plan's deepest wall penetration."""
    pos = np.asarray(plans["positions"], np.float64)
    at_goal = np.linalg.norm(pos[:, -1] - np.asarray(plans["goals"], np.float64),
                             axis=-1) <= GOAL_TOLERANCE
    depth = max_penetration(maze_of(plans), pos)
    return {"success": at_goal & (depth <= 0.0), "goal_missed": ~at_goal,
            "graze": at_goal & (depth > 0.0) & (depth <= GRAZE_DEPTH),
            "collision": at_goal & (depth > GRAZE_DEPTH), "depth": depth}


def against_reference(plans: Mapping[str, np.ndarray], reference: Mapping[str, np.ndarray]
                      ) -> tuple[int, int] | None:
    """(won, lost) of ``plans`` against ``reference`` plan by plan, or None when they do
    not share their key sets (no ``waypoints``, or different ones)."""
    if "waypoints" not in plans or "waypoints" not in reference:
        return None
    if not np.array_equal(np.asarray(plans["waypoints"]), np.asarray(reference["waypoints"])):
        return None
    return _won_lost(outcomes(plans)["success"], outcomes(reference)["success"])


def against_own_prior(plans: Mapping[str, np.ndarray]) -> tuple[int, int] | None:
    """(won, lost) of ``plans`` against the GP mean ξ each was drawn around
    (``prior_positions``, scored as a plan with the same goal), or None without it: what the
    network adds over its own prior, plan by plan, for any run of hgpmp or gp_mean."""
    if "prior_positions" not in plans:
        return None
    prior = outcomes({**plans, "positions": plans["prior_positions"]})["success"]
    return _won_lost(outcomes(plans)["success"], prior)


def _won_lost(mine: np.ndarray, theirs: np.ndarray) -> tuple[int, int]:
    return int((mine & ~theirs).sum()), int((theirs & ~mine).sum())


def failures_table(runs: RunSet, plans: Mapping[str, Mapping[str, np.ndarray]]) -> Table:
    """One row per Maze2D task × method over the finished seeds whose plans are in
    ``plans`` (keyed by evaluation run id): mean shares of the outcomes, the median depth of
    the plans that touch a wall, and the paired count against ξ (module docstring)."""
    cells = runs.finished_cells()
    rows, records = [], []
    for task, method, jobs in runs.cells_with_plans("maze2d", plans):
        per = [outcomes(plans[j.eval_run_id]) for j in jobs]
        share = {k: float(np.mean([p[k].mean() for p in per])) for k in OUTCOMES}
        depths = np.concatenate([p["depth"][p["depth"] > 0] for p in per])
        paired = {}
        for job in jobs:
            ref = cells.get((task, REFERENCE, job.seed))
            if method != REFERENCE and ref is not None and ref.eval_run_id in plans:
                pair = against_reference(plans[job.eval_run_id], plans[ref.eval_run_id])
                if pair is not None:
                    paired[job.seed] = pair
        won, lost = (sum(p[0] for p in paired.values()), sum(p[1] for p in paired.values()))
        rows.append([task_label(task), method_label(method), str(len(jobs)),
                     *(f"{100 * share[k]:.1f} %" for k in OUTCOMES),
                     f"{np.median(depths):.3f}" if len(depths) else MISSING,
                     f"{won} / {lost} ({len(paired)} seed{'s' * (len(paired) > 1)})"
                     if paired else MISSING,
                     ", ".join(f"s{s}: {w} / {x}" for s, (w, x) in paired.items())
                     or MISSING])
        records.append({"task": task, "method": method, **share,
                        "paired": {str(s): list(p) for s, p in paired.items()}})
    notes = [f"Each plan is exactly one of: success, goal missed (> {GOAL_TOLERANCE} from the "
             f"goal), graze (goal reached, at most {GRAZE_DEPTH} into a wall: as deep as the "
             "data's own wall contacts) or collision (deeper); shares are means over seeds. "
             "Won / lost: plans the method succeeds on and ξ (gp_mean, same task, seed and key "
             "sets) fails, and the reverse, summed over the seeds that pair."]
    return Table("maze_failures", f"Maze2D: how plans fail, and against ξ ({runs.source})",
                 COLUMNS, rows, notes, records)
