"""Write the tables and figures of a run set to a folder, and log them to the sweep's parent.

Outputs (in ``out_dir``): ``table1``, ``diagnostics``, ``closed_loop`` (Maze2D runs
evaluated in closed loop), ``executed`` (KUKA: geometric and executed success),
``kuka_reach`` (KUKA: flag timing or motion, from the plans), ``maze_failures`` (Maze2D:
how plans fail, and against ξ with the same keys, from the plans), ``table2``, ``ablations``
(on Maze2D with each row's plans against their own ξ) and ``missing`` as ``.md`` and ``.tex``;
``runs.csv`` (one row per finished job, :mod:`analysis.export`), and with ``plans_dir``
every job's ``plans.npz``;
``monitor_curves.png/.pdf`` (the 10-task monitor every ``experiment.eval.every`` steps)
with its numbers in ``monitor_curves.csv``; ``training_efficiency.png/.pdf``,
``training_efficiency.csv`` and ``steps_to_threshold.md`` from the saved 100-task points
(:mod:`analysis.efficiency`, runs trained with ``experiment.eval.curve_points``);
``upper_curve`` (``.md``/``.tex``/``.csv``/``.png``/``.pdf``: the upper levels' held-out
figures over training, :mod:`analysis.upper_curve`, upper levels trained with
``experiment.upper.report.every``);
per task ``velocity_consistency_<task>``, ``samples_<task>`` and
``denoising_<task>`` (``.png``/``.pdf``); and ``report.md``, which gathers all of them.
A part that cannot be made (no runs for it yet, an artifact missing) is skipped with a note
in ``report.md`` instead of failing the report. Every table but ``missing`` ends with a note
saying which evaluations it read (:meth:`analysis.runs.RunSet.evaluation_note`: the final
evaluation of each training run, and its sampler settings).
"""

from __future__ import annotations

import tempfile
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path

from analysis.ablations import ablation_table
from analysis.curves import collect_curves, plot_training_efficiency, write_curves_csv
from analysis.efficiency import write_efficiency
from analysis.export import export_plans, write_rows
from analysis.missing import missing_table
from analysis.paper import method_label, order_methods, task_family, task_label
from analysis.qualitative import (
    denoising_figure,
    kuka_samples_figure,
    load_chain,
    load_plans,
    maze_samples_figure,
    velocity_figure,
)
from analysis.runs import Job, RunSet, describe_runs, seed_key
from analysis.table_closed_loop import closed_loop_table, has_closed_loop
from analysis.table_diagnostics import diagnostics_table
from analysis.table_executed import executed_table, has_executed
from analysis.table_kuka_reach import reach_table
from analysis.table_maze_failures import failures_table
from analysis.table_success import success_table
from analysis.table_towers import has_towers, towers_table
from analysis.table_velocity import per_plan_velocity_mae, velocity_table
from analysis.tables import Table
from analysis.upper_curve import write_upper_curves
from hdiff.tracking import client, log_file

PARTS = ("table1", "table2", "curves", "training_efficiency", "upper_curve", "qualitative",
         "ablations")
ARTIFACT_DIR = "report"


@dataclass
class Report:
    """What :func:`build_report` wrote."""

    out_dir: Path
    files: list[Path] = field(default_factory=list)
    tables: dict[str, Table] = field(default_factory=dict)
    figures: list[Path] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)


def check_parts(what: Sequence[str]) -> list[str]:
    unknown = [w for w in what if w not in PARTS]
    if unknown:
        raise ValueError(f"unknown report part(s) {unknown}; choose from {list(PARTS)}")
    return list(what)


def first_seeds(runs: RunSet, task: str) -> dict[str, Job]:
    """Per method, the finished job of ``task`` with the lowest seed (methods in order)."""
    out: dict[str, Job] = {}
    cells = runs.finished_cells()
    for method in order_methods([m for (t, m, _) in cells if t == task]):
        seeds = sorted((s for (t, m, s) in cells if t == task and m == method), key=seed_key)
        out[method] = cells[(task, method, seeds[0])]
    return out


def _table(report: Report, table: Table, note: str | None = None) -> None:
    """Write ``table`` (with ``note`` added to its notes) and keep it in ``report``."""
    if note is not None:
        table.notes.append(note)
    report.tables[table.name] = table
    report.files += table.write(report.out_dir)


def _velocity_per_plan(runs: RunSet, cache: Path, report: Report) -> dict:
    """Per-plan velocity MAE of Maze2D cells that have a single finished seed."""
    counts: dict[tuple[str, str], list[Job]] = {}
    for (task, method, _), job in runs.finished_cells().items():
        if task_family(task) == "maze2d":
            counts.setdefault((task, method), []).append(job)
    out = {}
    for jobs in counts.values():
        if len(jobs) != 1:
            continue
        try:
            plans = load_plans(runs.tracking_uri, jobs[0].eval_run_id, cache)
        except (FileNotFoundError, ValueError) as err:
            report.notes.append(f"Table II: no per-plan interval for {jobs[0].task}/"
                                f"{jobs[0].method}: {err}")
            continue
        out[jobs[0].eval_run_id] = per_plan_velocity_mae(plans)
    return out


def _family_plans(runs: RunSet, cache: Path, report: Report, family: str, table: str,
                  jobs: Iterable[Job] | None = None) -> dict:
    """The plans of every finished job of the task ``family`` (of the grid's cells, or of
    ``jobs``), keyed by evaluation run id (a job without them is a note of ``table``)."""
    out = {}
    for job in runs.finished_cells().values() if jobs is None else jobs:
        if task_family(job.task) != family or not job.finished or job.eval_run_id in out:
            continue
        try:
            out[job.eval_run_id] = load_plans(runs.tracking_uri, job.eval_run_id, cache)
        except (FileNotFoundError, ValueError) as err:
            report.notes.append(f"{table}: no plans for {job.task}/{job.method}/s{job.seed}: "
                                f"{err}")
    return out


def _curves(runs: RunSet, report: Report) -> None:
    curves, dataset_ar = collect_curves(runs)
    if not curves:
        report.notes.append("Training-efficiency figure skipped: no training run logged "
                            "eval/roughness or eval/success_rate yet.")
        return
    stem = report.out_dir / "monitor_curves"
    paths = plot_training_efficiency(curves, dataset_ar, stem,
                                     title="AR and SR over training (the 10-task monitor)")
    report.figures += paths
    report.files += paths + [write_curves_csv(curves, stem.with_suffix(".csv"))]


def _qualitative(runs: RunSet, cache: Path, report: Report) -> None:
    for task in runs.tasks:
        jobs = first_seeds(runs, task)
        if not jobs:
            report.notes.append(f"Qualitative figures of {task} skipped: no finished "
                                "evaluation run.")
            continue
        plans, chains = {}, {}
        for method, job in jobs.items():
            try:
                plans[method] = load_plans(runs.tracking_uri, job.eval_run_id, cache)
            except (FileNotFoundError, ValueError) as err:
                report.notes.append(f"{task}/{method}: no plans for the figures: {err}")
            try:
                chains[method] = load_chain(runs.tracking_uri, job.eval_run_id, cache)
            except (FileNotFoundError, ValueError) as err:
                report.notes.append(f"{task}/{method}: no denoising chain: {err}")
        seeds = ", ".join(f"{method_label(m)} s{j.seed}" for m, j in jobs.items()
                          if m in plans)
        label = task_label(task)
        paths: list[Path] = []
        maze_name = None
        if plans and task_family(task) == "maze2d":
            maze_name = str(next(iter(plans.values()))["maze"])
            paths += velocity_figure(plans, report.out_dir / f"velocity_consistency_{task}",
                                     title=f"{label}: velocity consistency ({seeds})")
            paths += maze_samples_figure(plans, report.out_dir / f"samples_{task}",
                                         title=f"{label}: sample plans ({seeds})")
        elif plans and task_family(task) == "kuka":
            paths += kuka_samples_figure(plans, report.out_dir / f"samples_{task}",
                                         title=f"{label}: sample plans ({seeds})")
        if chains:
            paths += denoising_figure(chains, report.out_dir / f"denoising_{task}",
                                      maze_name=maze_name, plans_by_method=plans,
                                      title=f"{label}: reverse diffusion, prior sample (left) "
                                            "to plan (right)")
        report.figures += paths
        report.files += paths


def build_report(runs: RunSet, out_dir: str | Path, what: Sequence[str] = PARTS,
                 plans_dir: str | Path | None = None) -> Report:
    """Write the parts ``what`` (see :data:`PARTS`) of ``runs`` to ``out_dir``; the missing
    jobs table, ``runs.csv`` and ``report.md`` are always written, and with ``plans_dir``
    every finished job's plans."""
    parts = check_parts(what)
    report = Report(Path(out_dir))
    report.out_dir.mkdir(parents=True, exist_ok=True)
    report.notes += runs.notes + runs.duplicate_notes()
    reads = runs.evaluation_note()
    with tempfile.TemporaryDirectory(prefix="hdiff-report-") as tmp:
        cache = Path(tmp)
        if "table1" in parts:
            _table(report, success_table(runs), reads)
            _table(report, diagnostics_table(runs), reads)
            if has_closed_loop(runs):
                _table(report, closed_loop_table(runs), reads)
            if has_executed(runs):
                _table(report, executed_table(runs), reads)
                _table(report, reach_table(runs, _family_plans(runs, cache, report, "kuka",
                                                               "KUKA reach table")), reads)
            if has_towers(runs):
                _table(report, towers_table(runs), reads)
            if any(task_family(t) == "maze2d" for t in runs.tasks):
                _table(report, failures_table(runs, _family_plans(
                    runs, cache, report, "maze2d", "Maze2D failures table")), reads)
        if "table2" in parts:
            if any(task_family(t) == "maze2d" for t in runs.tasks):
                _table(report, velocity_table(runs, _velocity_per_plan(runs, cache, report)),
                       reads)
            else:
                report.notes.append("Table II skipped: the runs hold no Maze2D task.")
        if "ablations" in parts:
            grid = [j for j in runs.jobs if runs.in_grid(j)]
            maze_plans = (_family_plans(runs, cache, report, "maze2d", "Ablations table", grid)
                          if any(task_family(j.task) == "maze2d" for j in grid) else None)
            _table(report, ablation_table(runs, plans=maze_plans), reads)
        if "curves" in parts:
            _curves(runs, report)
        if "training_efficiency" in parts:
            paths, notes = write_efficiency(runs, report.out_dir)
            report.figures += [p for p in paths if p.suffix == ".png"]
            report.files += paths
            report.notes += notes
        if "upper_curve" in parts:
            paths, notes, table = write_upper_curves(runs, report.out_dir)
            if table is not None:
                _table(report, table)
            report.figures += [p for p in paths if p.suffix == ".png"]
            report.files += paths
            report.notes += notes
        if "qualitative" in parts:
            _qualitative(runs, cache, report)
        if plans_dir is not None:
            paths, notes = export_plans(runs, Path(plans_dir), cache)
            report.files += paths
            report.notes += notes
    report.files.append(write_rows(runs, report.out_dir / "runs.csv"))
    _table(report, missing_table(runs))
    report.files.append(write_index(runs, report))
    return report


def write_index(runs: RunSet, report: Report) -> Path:
    """``report.md``: what was read, every table, every figure, the notes."""
    counts = describe_runs(runs)
    stamp = datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    lines = [f"# hdiff report: {runs.source}", "",
             f"Store `{runs.tracking_uri}`, generated {stamp}. {counts['finished']} of "
             f"{counts['expected']} expected jobs finished ({counts['jobs']} jobs read; "
             f"{counts['missing']} missing).", ""]
    if runs.parent_run_id:
        lines += [f"Sweep parent run: `{runs.parent_run_id}`.", ""]
    for name in ("table1", "diagnostics", "closed_loop", "executed", "towers", "table2",
                 "ablations", "upper_curve"):
        if name in report.tables:
            lines += [report.tables[name].to_markdown(), ""]
    if report.figures:
        lines += ["### Figures", ""]
        for fig in (f for f in report.figures if f.suffix == ".png"):
            lines += [f"![{fig.stem}]({fig.name})", f"`{fig.name}` (and `{fig.stem}.pdf`)", ""]
    lines += [report.tables["missing"].to_markdown(), ""]
    if report.notes:
        lines += ["### Notes", ""] + [f"- {n}" for n in report.notes] + [""]
    path = report.out_dir / "report.md"
    path.write_text("\n".join(lines))
    return path


def log_to_parent(runs: RunSet, report: Report) -> str:
    """Log every file of ``report`` under ``report/`` of the sweep's parent run; its id."""
    if runs.parent_run_id is None:
        raise ValueError(f"{runs.source} has no sweep parent run (tag hdiff.role = sweep) to "
                         "log to; read the runs with --sweep NAME, or drop --log-to-parent")
    mlc = client(runs.tracking_uri)
    for path in report.files:
        log_file(mlc, runs.parent_run_id, path, ARTIFACT_DIR)
    return runs.parent_run_id
