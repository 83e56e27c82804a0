"""Table II: Maze2D velocity MAE per method, mean ± 95% CI, beside the paper.

Velocity MAE of a plan: mean over steps t < H-1 and both axes of
|v_t − (p_{t+1} − p_t) / dt| (paper Sec. V-C; our units are world units per second).
Across seeds the interval is Student-t; with one seed it is the Student-t interval over that
run's plans when their per-plan MAE is known (from ``plans.npz``), else there is none.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from analysis.paper import PAPER_VELOCITY_MAE, method_label, task_family, task_label
from analysis.runs import RunSet, seed_key
from analysis.stats import mean_estimate
from analysis.tables import MISSING, Table, format_estimate

METRIC = "eval/velocity_mae"
COLUMNS = ["Task", "Method", "Velocity MAE (mean ± 95% CI)", "Interval", "Per seed",
           "Seeds done", "Paper"]


def per_plan_velocity_mae(plans: Mapping[str, np.ndarray]) -> np.ndarray:
    """(B,) velocity MAE of each Maze2D plan (formula in the module docstring)."""
    for key in ("positions", "velocities", "dt"):
        if key not in plans:
            raise ValueError(f"plans lack {key!r}; pass a Maze2D plans.npz from hdiff-eval")
    from hdiff.tasks.maze2d.metrics import velocity_mae_per_plan

    return velocity_mae_per_plan(plans["positions"], plans["velocities"], float(plans["dt"]))


def velocity_table(runs: RunSet, per_plan: Mapping[str, np.ndarray] | None = None) -> Table:
    """Table II over the Maze2D tasks of ``runs``; ``per_plan`` maps an evaluation run id to
    its per-plan MAE (used for one-seed intervals)."""
    per_plan = per_plan or {}
    cells = runs.finished_cells()
    rows, records = [], []
    for task in (t for t in runs.tasks if task_family(t) == "maze2d"):
        for method in runs.methods:
            jobs = sorted((j for (t, m, _), j in cells.items() if t == task and m == method
                           and METRIC in j.metrics), key=lambda j: seed_key(j.seed))
            paper = PAPER_VELOCITY_MAE.get(method)
            paper_cell = MISSING if paper is None else f"{paper:.4f}"
            done = f"{len(jobs)}/{len(runs.seeds)}"
            if not jobs:
                rows.append([task_label(task), method_label(method), MISSING, MISSING, MISSING,
                             done, paper_cell])
                records.append({"task": task, "method": method, "estimate": None,
                                "values": [], "seeds": [], "paper": paper})
                continue
            values = [j.metrics[METRIC] for j in jobs]
            items = per_plan.get(jobs[0].eval_run_id) if len(jobs) == 1 else None
            est = mean_estimate(values, None if items is None else list(items))
            rows.append([task_label(task), method_label(method), format_estimate(est, 4),
                         est.describe(),
                         ", ".join(f"s{j.seed}: {v:.4f}" for j, v in zip(jobs, values,
                                                                          strict=True)),
                         done, paper_cell])
            records.append({"task": task, "method": method, "estimate": est, "values": values,
                            "seeds": [j.seed for j in jobs], "paper": paper})
    notes = ["Paper: the paper's Maze2D column is not split by maze; it is repeated beside "
             "each maze. Ours is in world units per second (dt = 0.01 s); the paper does not "
             "state its units.",
             "Interval: Student-t 95% interval across seeds; with one seed, across that run's "
             "plans."]
    return Table("table2", f"Table II: Maze2D velocity MAE ({runs.source})", COLUMNS, rows,
                 notes, records)
