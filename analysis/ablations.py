"""Ablation tables: group a sweep's runs by the params that vary among them.

A param (flattened config key ``config.*`` / ``experiment.*`` of the training run) is an
ablation *factor* when it takes at least two values (absent counts as a value) among the
runs of one task and method, and is not the seed itself (equal to ``hdiff.seed`` in every
run). Each (task, method, factor values) is one row: success, AR and (Maze2D) velocity MAE
with 95% intervals across its seeds (:mod:`analysis.stats`), and, given the plans, the
plans won and lost against their own prior ξ over the seeds
(:func:`analysis.table_maze_failures.against_own_prior`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from analysis.paper import method_label, order_methods, order_tasks, task_family, task_label
from analysis.runs import Job, RunSet, newest_by, seed_key
from analysis.stats import mean_estimate, success_estimate
from analysis.table_maze_failures import against_own_prior
from analysis.tables import MISSING, Table, format_estimate

PREFIXES = ("config.", "experiment.")
DISPLAY_PREFIXES = ("config.method.", "config.task.", "config.", "experiment.")


def ablation_factors(jobs: Sequence[Job]) -> list[str]:
    """The params that vary within some (task, method) group of ``jobs`` (sorted)."""
    trained = [j for j in jobs if j.train_run is not None]
    keys = sorted({k for j in trained for k in j.params if k.startswith(PREFIXES)})
    groups: dict[tuple[str, str], list[Job]] = {}
    for job in trained:
        groups.setdefault((job.task, job.method), []).append(job)
    out = []
    for key in keys:
        if all(j.params.get(key) == j.seed for j in trained):
            continue
        if any(len({j.params.get(key) for j in group}) > 1 for group in groups.values()):
            out.append(key)
    return out


def display_names(factors: Sequence[str]) -> dict[str, str]:
    """Short column names: the key without its ``config.method.``-like prefix, unless two
    factors would then share a name."""
    def short(key: str) -> str:
        for prefix in DISPLAY_PREFIXES:
            if key.startswith(prefix):
                return key[len(prefix):]
        return key

    names = {k: short(k) for k in factors}
    clash = {n for n in names.values() if list(names.values()).count(n) > 1}
    return {k: (k if n in clash else n) for k, n in names.items()}


def _value_key(value: str | None) -> tuple[int, float, str]:
    if value is None:
        return (2, 0.0, "")
    try:
        return (0, float(value), value)
    except ValueError:
        return (1, 0.0, value)


def _per_seed(jobs: list[Job]) -> list[Job]:
    best = newest_by(jobs, lambda j: j.seed)
    return [best[s] for s in sorted(best, key=seed_key)]


def _against_prior(jobs: Sequence[Job], plans: Mapping[str, Mapping[str, np.ndarray]]
                   ) -> tuple[int, int, int] | None:
    """(won, lost, seeds) against ξ summed over the jobs whose Maze2D plans hold ξ."""
    pairs = [against_own_prior(plans[j.eval_run_id]) for j in jobs
             if task_family(j.task) == "maze2d" and j.eval_run_id in plans]
    pairs = [p for p in pairs if p is not None]
    if not pairs:
        return None
    return sum(p[0] for p in pairs), sum(p[1] for p in pairs), len(pairs)


def ablation_table(runs: RunSet, factors: Sequence[str] | None = None,
                   plans: Mapping[str, Mapping[str, np.ndarray]] | None = None) -> Table:
    """One row per task, method and combination of ``factors`` (default: detected); with
    ``plans`` (keyed by evaluation run id) also the column against each plan's own ξ."""
    jobs = [j for j in runs.jobs if runs.in_grid(j)]
    factors = list(ablation_factors(jobs) if factors is None else factors)
    names = display_names(factors)
    trained = [j for j in jobs if j.train_run is not None]
    groups: dict[tuple, list[Job]] = {}
    for job in trained:
        values = tuple(job.params.get(k) for k in factors)
        groups.setdefault((job.task, job.method, values), []).append(job)
    task_rank = {t: i for i, t in enumerate(order_tasks([k[0] for k in groups]))}
    method_rank = {m: i for i, m in enumerate(order_methods([k[1] for k in groups]))}
    columns = (["Task", "Method"] + [names[k] for k in factors]
               + ["Success (mean ± 95% CI)"]
               + ([] if plans is None else ["Against own ξ: won / lost"])
               + ["AR (mean ± 95% CI)", "Velocity MAE (mean ± 95% CI)", "Seeds done"])
    rows, records = [], []
    for key in sorted(groups, key=lambda k: (task_rank[k[0]], method_rank[k[1]],
                                             [_value_key(v) for v in k[2]])):
        task, method, values = key
        members = _per_seed(groups[key])
        done = [j for j in members if j.finished and "eval/success_rate" in j.metrics]
        success = ar = vel = None
        if done:
            success = success_estimate([j.metrics["eval/success_rate"] for j in done],
                                       done[0].trials)
            ars = [j.metrics["eval/roughness"] for j in done if "eval/roughness" in j.metrics]
            ar = mean_estimate(ars) if ars else None
            vels = [j.metrics["eval/velocity_mae"] for j in done
                    if "eval/velocity_mae" in j.metrics]
            vel = mean_estimate(vels) if vels and task_family(task) == "maze2d" else None
        paired = None if plans is None else _against_prior(done, plans)
        against = [] if plans is None else [
            MISSING if paired is None else
            f"{paired[0]} / {paired[1]} ({paired[2]} seed{'s' * (paired[2] > 1)})"]
        rows.append([task_label(task), method_label(method)]
                    + [MISSING if v is None else v for v in values]
                    + [format_estimate(success)] + against
                    + [format_estimate(ar, 4), format_estimate(vel, 4),
                       f"{len(done)}/{len(members)}"])
        records.append({"task": task, "method": method,
                        "factors": dict(zip(factors, values, strict=True)),
                        "success": success, "roughness": ar, "velocity_mae": vel,
                        "against_prior": None if paired is None else list(paired[:2]),
                        "seeds": [j.seed for j in done], "runs": len(members)})
    notes = [f"Factors (params that vary within a task and method): "
             f"{', '.join(factors) if factors else 'none found'}.",
             "Interval: Student-t 95% across seeds; one seed: Wilson for success, none for "
             "AR and velocity MAE. AR is mean ||x_{t+1} - x_t|| of the plans."]
    if plans is not None:
        notes.append("Against own ξ: plans that succeed where the GP mean ξ they were drawn "
                     "around (prior_positions, scored as a plan) fails, and the reverse, "
                     "summed over the seeds whose plans hold ξ (Maze2D hgpmp and gp_mean).")
    skipped = len(jobs) - len(trained)
    if skipped:
        notes.append(f"{skipped} evaluation run(s) without a training run (no params) are left "
                     "out.")
    return Table("ablations", f"Ablations ({runs.source})", columns, rows, notes, records)
