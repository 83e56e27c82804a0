"""Maze2D closed-loop table: the plans tracked in the MuJoCo PointMaze (D4RL protocol).

Columns: closed-loop success (final distance to the goal within tolerance) with the same
intervals as Table I, and the D4RL-normalised score 100 (R − R_min) / (R_max − R_min) with a
Student-t interval across seeds (none with one seed). Made only when the evaluation runs
logged ``eval/closed_loop_success_rate`` (``experiment.eval.closed_loop = true``).
"""

from __future__ import annotations

from analysis.paper import method_label, task_family, task_label
from analysis.runs import RunSet, seed_key
from analysis.stats import mean_estimate, success_estimate
from analysis.tables import MISSING, Table, format_estimate

SUCCESS = "eval/closed_loop_success_rate"
SCORE = "eval/normalized_score"
COLUMNS = ["Task", "Method", "Closed-loop success (mean ± 95% CI)", "Interval",
           "D4RL score (mean ± 95% CI)", "Seeds done"]


def has_closed_loop(runs: RunSet) -> bool:
    return any(SUCCESS in j.metrics for j in runs.finished_cells().values())


def closed_loop_table(runs: RunSet) -> Table:
    """One row per Maze2D task × method of ``runs``."""
    cells = runs.finished_cells()
    rows, records = [], []
    for task in (t for t in runs.tasks if task_family(t) == "maze2d"):
        for method in runs.methods:
            jobs = sorted((j for (t, m, _), j in cells.items() if t == task and m == method
                           and SUCCESS in j.metrics), key=lambda j: seed_key(j.seed))
            done = f"{len(jobs)}/{len(runs.seeds)}"
            if not jobs:
                rows.append([task_label(task), method_label(method), MISSING, MISSING, MISSING,
                             done])
                records.append({"task": task, "method": method, "success": None,
                                "score": None})
                continue
            success = success_estimate([j.metrics[SUCCESS] for j in jobs], jobs[0].trials)
            scores = [j.metrics[SCORE] for j in jobs if SCORE in j.metrics]
            score = mean_estimate(scores) if scores else None
            rows.append([task_label(task), method_label(method), format_estimate(success),
                         success.describe(), format_estimate(score, 1), done])
            records.append({"task": task, "method": method, "success": success,
                            "score": score})
    notes = ["Closed loop: each plan is tracked in the MuJoCo PointMaze for D4RL's episode "
             "length; success = final distance to the goal within tolerance. The paper reports "
             "open-loop plan success only (Table I).",
             "Interval: Student-t 95% across seeds; one seed: Wilson for success, none for the "
             "score."]
    return Table("closed_loop", f"Maze2D closed-loop tracking ({runs.source})", COLUMNS, rows,
                 notes, records)
