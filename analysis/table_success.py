"""Table I: success per task and method, k/n and mean ± 95% CI across seeds, beside the paper.

k = round(success_rate · n) per seed, n the run's evaluation tasks; the interval is the
Student-t interval across seeds, or with one seed the Wilson interval of that run
(:mod:`analysis.stats`).
"""

from __future__ import annotations

from analysis.paper import PAPER_SUCCESS, PAPER_TRIALS, method_label, task_family, task_label
from analysis.runs import RunSet, seed_key
from analysis.stats import success_estimate
from analysis.tables import MISSING, Table, format_estimate

METRIC = "eval/success_rate"
COLUMNS = ["Task", "Method", "Success (k/n)", "Mean ± 95% CI", "Interval", "Per seed (k)",
           "Seeds done", "Paper"]


def paper_success(task: str, method: str) -> int | None:
    return PAPER_SUCCESS.get(task_family(task), {}).get(method)


def success_table(runs: RunSet) -> Table:
    """Table I of ``runs`` (one row per task × method of the expected grid)."""
    cells = runs.finished_cells()
    rows, records, notes = [], [], []
    for task in runs.tasks:
        for method in runs.methods:
            jobs = sorted((j for (t, m, _), j in cells.items() if t == task and m == method
                           and METRIC in j.metrics), key=lambda j: seed_key(j.seed))
            paper = paper_success(task, method)
            paper_cell = MISSING if paper is None else f"{paper}/{PAPER_TRIALS}"
            done = f"{len(jobs)}/{len(runs.seeds)}"
            if not jobs:
                rows.append([task_label(task), method_label(method), MISSING, MISSING,
                             MISSING, MISSING, done, paper_cell])
                records.append({"task": task, "method": method, "estimate": None, "k": [],
                                "trials": None, "seeds": [], "paper": paper})
                continue
            trials = jobs[0].trials
            if any(j.trials != trials for j in jobs):
                notes.append(f"{task}/{method}: seeds were evaluated on different task counts "
                             f"{sorted({j.trials for j in jobs})}; k/n uses {trials}")
            rates = [j.metrics[METRIC] for j in jobs]
            ks = [round(r * j.trials) for r, j in zip(rates, jobs, strict=True)]
            est = success_estimate(rates, trials)
            k_mean = sum(ks) / len(ks)
            rows.append([task_label(task), method_label(method), f"{round(k_mean, 1):g}/{trials}",
                         format_estimate(est), est.describe(),
                         ", ".join(f"s{j.seed}: {k}" for j, k in zip(jobs, ks, strict=True)),
                         done, paper_cell])
            records.append({"task": task, "method": method, "estimate": est, "k": ks,
                            "trials": trials, "seeds": [j.seed for j in jobs], "paper": paper})
    if any(task_family(t) == "maze2d" for t in runs.tasks):
        notes.append("Paper: the paper reports one Maze2D number per method, not split by maze; "
                     "it is repeated beside each maze.")
    notes.append("Interval: Student-t 95% interval across seeds; with one seed, the Wilson 95% "
                 "interval of that run's k successes out of n.")
    return Table("table1", f"Table I: task success rate over evaluation tasks ({runs.source})",
                 COLUMNS, rows, notes, records)
