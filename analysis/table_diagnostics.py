"""Diagnostics beside Table I: what the upper level handed over and what the lower level
did with it, per task and method, averaged over the finished seeds.

Columns (final evaluation metrics; "—" where a method has none): success, the share of
plans with an upper-level waypoint in a wall, success among those plans and among the
others, the rms distance between plan and GP mean ξ (how far the network moved from its
prior; 0 for ``gp_mean``), the start error |τ_0 − start|, velocity MAE and AR.
"""

from __future__ import annotations

import math

import numpy as np

from analysis.paper import method_label, task_label
from analysis.runs import RunSet
from analysis.tables import MISSING, Table

METRICS = {
    "Success": "eval/success_rate",
    "Waypoint in wall": "eval/waypoint_collision_rate",
    "Success, waypoint in wall": "eval/success_rate_wp_in_wall",
    "Success, waypoints free": "eval/success_rate_wp_free",
    "Plan − ξ rms": "eval/plan_prior_rms",
    "Start error": "eval/start_error",
    "Velocity MAE": "eval/velocity_mae",
    "AR": "eval/roughness",
}


def _mean(values: list[float]) -> str:
    vals = [v for v in values if not math.isnan(v)]
    return f"{np.mean(vals):.3g}" if vals else MISSING


def diagnostics_table(runs: RunSet) -> Table:
    cells = runs.finished_cells()
    rows, records = [], []
    for task in runs.tasks:
        for method in runs.methods:
            jobs = [j for (t, m, _), j in cells.items() if t == task and m == method]
            if not jobs:
                continue
            row = [task_label(task), method_label(method), str(len(jobs))]
            record = {"task": task, "method": method}
            for name, key in METRICS.items():
                vals = [j.metrics[key] for j in jobs if key in j.metrics]
                row.append(_mean(vals))
                record[name] = vals
            rows.append(row)
            records.append(record)
    notes = ["Means over the finished seeds of each cell; success split by whether the plan's "
             "upper-level waypoints put the ball inside a wall (NaN seeds, with no plan in a "
             "group, are left out)."]
    return Table("diagnostics", f"Diagnostics beside Table I ({runs.source})",
                 ["Task", "Method", "Seeds", *METRICS], rows, notes, records)
