"""Training efficiency on the headline metric (issue 20): the ``curve/*`` points.

With ``experiment.eval.curve_points = k`` every lower level is saved and scored at k
checkpoints (each twice the previous step, the last the budget) on the final evaluation's
tasks (``hdiff.pipeline.callbacks.CurveCallback``), so its last point is Table I's.  Per
task and method, the point at step s is the mean over the seeds that logged s:

* success (Maze2D: open loop, ``curve/success_rate``; KUKA: executed in pybullet,
  ``curve/executed_success_rate``): with ≥ 2 seeds the Student-t 95 % interval across
  seeds, with one the Wilson interval of its k successes out of n tasks; clipped to [0, 1];
* AR (``curve/roughness``), with the data's AR as the reference line; its interval is
  clipped below at 0 (AR is a mean of step lengths);
* on KUKA also the geometric success (``curve/success_rate``), in the CSV only: the prior
  alone saturates it (gp_mean 100), so it is not the figure's headline.

gp_mean trains nothing: its final evaluation is a flat line with its interval.  A curve
has reached a *plateau* when its last two points lie within each other's interval.
*Steps to threshold*: per seed, the first checkpoint at which success reaches a level ×
the best method's final success, or AR comes within 10 % of the data's; the table gives
the mean over the seeds that reached it (and how many did).
"""

from __future__ import annotations

import csv
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.ticker import NullFormatter  # noqa: E402

from analysis.curves import COLORS  # noqa: E402
from analysis.figures import save_figure  # noqa: E402
from analysis.paper import method_label, task_family, task_label  # noqa: E402
from analysis.runs import RunSet, metric_history  # noqa: E402
from analysis.stats import t_interval, wilson_interval  # noqa: E402

#: per task family: (success metric, its name in legends)
SUCCESS = {"maze2d": ("success_rate", "open-loop success"),
           "kuka": ("executed_success_rate", "executed success")}
#: per task family: further metrics written to the CSV (not plotted)
CSV_ALSO = {"kuka": ("success_rate",)}
AR = "roughness"
LEVELS = (0.5, 0.8)
AR_WITHIN = 0.10


@dataclass
class Points:
    """One metric of one task × method over training: per step the seeds' values."""

    task: str
    method: str
    metric: str
    by_step: dict[int, list[float]]
    n_tasks: int
    flat: bool = False      # a method that trains nothing (its final evaluation)

    def interval(self, step: int) -> tuple[float, float, float]:
        vals = self.by_step[step]
        if len(vals) >= 2:
            est = t_interval(vals)
            mean, low, high = est.mean, est.low, est.high
        elif self.metric != AR:
            est = wilson_interval(round(vals[0] * self.n_tasks), self.n_tasks)
            mean, low, high = vals[0], est.low, est.high
        else:
            mean = low = high = vals[0]
        low = max(0.0, low)          # success and AR are both non-negative
        if self.metric != AR:
            high = min(1.0, high)
        return mean, low, high

    @property
    def steps(self) -> list[int]:
        return sorted(self.by_step)

    def plateau(self) -> bool | None:
        """Whether the last two points lie within each other's interval (None: < 2)."""
        if len(self.steps) < 2:
            return None
        (m1, l1, h1), (m2, l2, h2) = (self.interval(s) for s in self.steps[-2:])
        return l2 <= m1 <= h2 and l1 <= m2 <= h1


def success_metric(task: str) -> str:
    return SUCCESS.get(task_family(task), SUCCESS["maze2d"])[0]


def collect(runs: RunSet) -> tuple[list[Points], dict[str, float], dict]:
    """The points of every task × method of ``runs``, the data's AR per task, and per
    (task, method, metric) the per-seed histories (for steps to threshold)."""
    points, data_ar, per_seed = [], {}, {}
    for task in runs.tasks:
        metrics = (success_metric(task), *CSV_ALSO.get(task_family(task), ()), AR)
        for method in runs.methods:
            jobs = [j for j in runs.cells().values() if j.task == task
                    and j.method == method and j.train_run is not None]
            for metric in metrics:
                hists = {j.seed: metric_history(runs.tracking_uri, j.run_id, f"curve/{metric}")
                         for j in jobs}
                hists = {s: h for s, h in hists.items() if h}
                n_tasks = max((j.trials for j in jobs), default=0)
                if hists:
                    by_step: dict[int, list[float]] = {}
                    for hist in hists.values():
                        for step, value in hist:
                            by_step.setdefault(int(step), []).append(float(value))
                    points.append(Points(task, method, metric, by_step, n_tasks))
                    per_seed[(task, method, metric)] = hists
                    continue
                finals = [j.metrics[f"eval/{metric}"] for j in jobs
                          if j.finished and f"eval/{metric}" in j.metrics]
                if finals and not any(j.train_run.data.metrics.get("train/loss") is not None
                                      for j in jobs):
                    points.append(Points(task, method, metric, {0: finals}, n_tasks, True))
            for j in jobs:
                if "eval/dataset_roughness" in j.metrics:
                    data_ar[task] = float(j.metrics["eval/dataset_roughness"])
    return points, data_ar, per_seed


def write_csv(points: Sequence[Points], path: Path) -> Path:
    """One row per (task, method, metric, step); a flat line's step is 0."""
    with Path(path).open("w", newline="") as fh:
        out = csv.writer(fh)
        out.writerow(["task", "method", "metric", "step", "mean", "low", "high", "seeds",
                      "n_tasks"])
        for p in points:
            for step in p.steps:
                mean, low, high = p.interval(step)
                out.writerow([p.task, p.method, p.metric, step, f"{mean:.6g}", f"{low:.6g}",
                              f"{high:.6g}", len(p.by_step[step]), p.n_tasks])
    return Path(path)


def first_step(hist: Sequence[tuple[int, float]], reached) -> int | None:
    """The first logged step whose value satisfies ``reached``, or None."""
    return next((int(s) for s, v in sorted(hist) if reached(v)), None)


def thresholds(points: Sequence[Points], per_seed: dict, data_ar: dict[str, float]
               ) -> list[dict]:
    """Steps-to-threshold rows (module docstring), one per task × method × threshold."""
    rows = []
    for task in dict.fromkeys(p.task for p in points):
        metric = success_metric(task)
        finals = [p.interval(p.steps[-1])[0] for p in points
                  if p.task == task and p.metric == metric and not p.flat]
        best = max(finals, default=0.0)
        targets = [(f"success ≥ {lvl:g} × best final ({lvl * best:.3f})",
                    metric, lambda v, t=lvl * best: v >= t) for lvl in LEVELS]
        if task in data_ar:
            ar = data_ar[task]
            targets.append((f"AR within {AR_WITHIN:.0%} of the data's ({ar:.4f})", AR,
                            lambda v, a=ar: abs(v - a) <= AR_WITHIN * a))
        for p in points:
            if p.task != task or p.flat:
                continue
            for label, m, reached in targets:
                if p.metric != m:
                    continue
                seeds = per_seed[(task, p.method, m)]
                hits = [first_step(h, reached) for h in seeds.values()]
                got = [h for h in hits if h is not None]
                rows.append({"task": task, "method": p.method, "threshold": label,
                             "steps": float(np.mean(got)) if got else None,
                             "reached": len(got), "seeds": len(hits),
                             "budget": max(p.steps)})
    return rows


def ratio_line(rows: Sequence[dict], task: str, label: str, slow: str = "diffuser",
               fast: str = "hgpmp") -> str:
    """'Diffuser needs r× hgpmp's steps' for one threshold, or why there is no ratio."""
    get = {r["method"]: r for r in rows if r["task"] == task and r["threshold"] == label}
    a, b = get.get(slow), get.get(fast)
    if a is None or b is None:
        return "—"
    if b["steps"] is None:
        return f"{method_label(fast)} does not reach it"
    if a["steps"] is None:
        return f"> {a['budget'] / b['steps']:.0f}× ({method_label(slow)} not within its budget)"
    return f"{a['steps'] / b['steps']:.1f}×"


def write_thresholds(rows: Sequence[dict], points: Sequence[Points], path: Path) -> Path:
    lines = ["### Steps to threshold (first checkpoint reaching it; mean over the seeds "
             "that did)", "",
             "| Task | Method | Threshold | Steps | Seeds reaching it | Plateau at the end |",
             "|---|---|---|---|---|---|"]
    plateau = {(p.task, p.method, p.metric): p.plateau() for p in points}
    for r in rows:
        m = AR if r["threshold"].startswith("AR") else success_metric(r["task"])
        flag = plateau.get((r["task"], r["method"], m))
        text = {True: "yes", False: "**no** (still changing)", None: "—"}[flag]
        steps = "not reached" if r["steps"] is None else f"{r['steps']:.0f}"
        lines.append(f"| {task_label(r['task'])} | {method_label(r['method'])} | "
                     f"{r['threshold']} | {steps} | {r['reached']}/{r['seeds']} | {text} |")
    lines += ["", "Diffuser's steps over hgpmp's:", ""]
    for task in dict.fromkeys(r["task"] for r in rows):
        for label in dict.fromkeys(r["threshold"] for r in rows if r["task"] == task):
            lines.append(f"- {task_label(task)}, {label}: {ratio_line(rows, task, label)}")
    Path(path).write_text("\n".join(lines) + "\n")
    return Path(path)


def plot(points: Sequence[Points], data_ar: dict[str, float], stem: Path) -> list[Path]:
    """Success (top) and AR (bottom) against training steps (log scale), one column per
    task; gp_mean and the data's AR as flat lines; bands: 95 % intervals."""
    tasks = list(dict.fromkeys(p.task for p in points))
    fig, axes = plt.subplots(2, len(tasks), figsize=(4.8 * len(tasks), 6.6), squeeze=False)
    for col, task in enumerate(tasks):
        name = SUCCESS.get(task_family(task), SUCCESS["maze2d"])[1]
        for row, metric in enumerate((success_metric(task), AR)):
            ax = axes[row, col]
            mine = [p for p in points if p.task == task and p.metric == metric]
            learned = [s for p in mine if not p.flat for s in p.steps]
            span = (min(learned), max(learned)) if learned else (1, 2)
            for p in mine:
                color = COLORS.get(p.method)
                stats = np.array([p.interval(s) for s in p.steps])
                seeds = max(len(v) for v in p.by_step.values())
                label = f"{method_label(p.method)} ({seeds} seed{'s' * (seeds > 1)})"
                if p.flat:
                    xs = np.array(span)
                    ax.plot(xs, [stats[0, 0]] * 2, "--", color=color, label=label + ", final")
                    ax.fill_between(xs, stats[0, 1], stats[0, 2], color=color, alpha=0.15, lw=0)
                    continue
                if p.plateau() is False:
                    label += ", no plateau"
                ax.plot(p.steps, stats[:, 0], "-o", ms=3, color=color, label=label)
                ax.fill_between(p.steps, stats[:, 1], stats[:, 2], color=color, alpha=0.2, lw=0)
            if metric == AR and task in data_ar:
                ax.axhline(data_ar[task], ls=":", color="k", lw=1, label="data's AR")
            n = max((p.n_tasks for p in mine), default=0)
            ax.set_ylabel(f"{name} ({n} tasks per point)" if metric != AR else "AR")
            if metric != AR:
                ax.set_ylim(-0.03, 1.03)
                ax.set_title(task_label(task))
            ax.set_xscale("log")
            if learned:   # label the checkpoints themselves, not log-scale minor ticks
                ticks = sorted(set(learned))
                ax.set_xticks(ticks, [f"{t:g}" for t in ticks])
                ax.xaxis.set_minor_formatter(NullFormatter())
            ax.set_xlabel("training step (lower level)")
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7)
    fig.tight_layout()
    return save_figure(fig, stem)


def write_efficiency(runs: RunSet, out_dir: Path) -> tuple[list[Path], list[str]]:
    """Figure, CSV and steps-to-threshold table under ``out_dir``; (files, notes)."""
    points, data_ar, per_seed = collect(runs)
    if not any(not p.flat for p in points):
        return [], ["Training efficiency skipped: no run logged curve/* points (train with "
                    "experiment.eval.curve_points > 0, sweeps/training_efficiency.yaml)."]
    stem = Path(out_dir) / "training_efficiency"
    files = plot(points, data_ar, stem)
    files.append(write_csv(points, stem.with_suffix(".csv")))
    files.append(write_thresholds(thresholds(points, per_seed, data_ar), points,
                                  Path(out_dir) / "steps_to_threshold.md"))
    return files, []
