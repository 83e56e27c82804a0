"""The jobs of an incomplete sweep: every task × method × seed without a finished evaluation."""

from __future__ import annotations

from analysis.paper import method_label, task_label
from analysis.runs import RunSet
from analysis.tables import MISSING, Table

COLUMNS = ["Task", "Method", "Seed", "Status", "Training run", "Evaluation run"]


def missing_table(runs: RunSet) -> Table:
    """One row per missing job of ``runs``' expected grid (empty when the sweep is done)."""
    rows = []
    records = []
    for job in runs.missing():
        rows.append([task_label(job.task), method_label(job.method), job.seed, job.status,
                     job.train_run.info.run_id if job.train_run is not None else MISSING,
                     job.eval_run_id or MISSING])
        records.append({"task": job.task, "method": job.method, "seed": job.seed,
                        "status": job.status})
    expected = len(runs.tasks) * len(runs.methods) * len(runs.seeds)
    notes = [f"{len(rows)} of {expected} jobs (tasks {', '.join(runs.tasks)}; methods "
             f"{', '.join(runs.methods)}; seeds {', '.join(runs.seeds)}) have no finished "
             "evaluation run."]
    return Table("missing", f"Missing jobs ({runs.source})", COLUMNS, rows, notes, records)
