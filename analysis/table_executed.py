"""KUKA table: the paper's geometric success beside the executed one.

Geometric (paper Sec. V-C): the tool is within tolerance of the grasp point when the
(snapped) flag rises and of the place point when it falls; "raw flags" scores the same
plans on the planner's thresholded flags before snapping.  Executed: the plan replayed in
pybullet under position control, the block attached only when the flag rises within the
grasp tolerance, and the grasp block ending on the release block (docs/kuka.md).  Same
intervals as Table I.  Made when the evaluation runs logged ``eval/executed_success_rate``
(``experiment.eval.closed_loop = true``).
"""

from __future__ import annotations

from analysis.paper import method_label, task_family, task_label
from analysis.runs import RunSet, seed_key
from analysis.stats import success_estimate
from analysis.tables import MISSING, Table, format_estimate

EXECUTED = "eval/executed_success_rate"
#: column → metric, each summarised like Table I's success
RATES = {"Geometric success (paper)": "eval/success_rate",
         "Geometric, raw flags": "eval/success_rate_raw",
         "Executed success": EXECUTED,
         "Executed grasp": "eval/executed_grasp_rate"}
COLUMNS = ["Task", "Method", *RATES, "Per seed (geometric / executed, k)", "Seeds done"]


def has_executed(runs: RunSet) -> bool:
    return any(EXECUTED in j.metrics for j in runs.finished_cells().values())


def executed_table(runs: RunSet) -> Table:
    """One row per KUKA task × method of ``runs``."""
    cells = runs.finished_cells()
    rows, records = [], []
    for task in (t for t in runs.tasks if task_family(t) == "kuka"):
        for method in runs.methods:
            jobs = sorted((j for (t, m, _), j in cells.items() if t == task and m == method
                           and EXECUTED in j.metrics), key=lambda j: seed_key(j.seed))
            done = f"{len(jobs)}/{len(runs.seeds)}"
            record = {"task": task, "method": method}
            cols = []
            for key in RATES.values():
                vals = [j.metrics[key] for j in jobs if key in j.metrics]
                est = success_estimate(vals, jobs[0].trials) if vals else None
                record[key] = est
                cols.append(format_estimate(est))
            per_seed = ", ".join(
                f"s{j.seed}: {round(j.metrics['eval/success_rate'] * j.trials)} / "
                f"{round(j.metrics[EXECUTED] * j.trials)}" for j in jobs) or MISSING
            rows.append([task_label(task), method_label(method), *cols, per_seed, done])
            records.append(record)
    notes = ["Geometric: the paper's criterion on the snapped flags (every method's flags go "
             "through the same snapping to timing bins as the key times); raw flags: the same "
             "plans on the planner's thresholded flags.",
             "Executed: pybullet replay under position control; a block is attached only "
             "when its flag rises with the tool within the grasp tolerance; success = the "
             "grasp block ends on the release block.",
             "Interval: Student-t 95% across seeds; one seed: Wilson."]
    return Table("executed", f"KUKA stacking: geometric and executed success ({runs.source})",
                 COLUMNS, rows, notes, records)
