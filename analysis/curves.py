"""Training-efficiency figure (paper Fig. "AR and success rate over training").

The training callback logs ``eval/roughness`` (AR = mean ||x_{t+1} − x_t||) and
``eval/success_rate`` on fixed tasks every N steps. Per task and method, the curve at step
s is the mean over the seeds that logged step s, with a Student-t 95% band when at least two
did; the dataset's AR (``eval/dataset_roughness``) is the dashed reference line.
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

from analysis.figures import save_figure  # noqa: E402
from analysis.paper import method_label, task_label  # noqa: E402
from analysis.runs import RunSet, metric_history  # noqa: E402
from analysis.stats import t_interval  # noqa: E402

#: figure row -> (metric, axis label)
METRICS = {"roughness": ("eval/roughness", "AR"), "success": ("eval/success_rate", "SR")}
DATASET_AR = "eval/dataset_roughness"
COLORS = {"diffuser": "tab:blue", "diffuser_keycond": "tab:green", "edmp": "tab:purple",
          "hgpmp": "tab:red", "gp_mean": "tab:gray", "data": "black"}


@dataclass
class Curve:
    """Mean of one metric over seeds at each logged step, with its band (low = high = mean
    where fewer than two seeds logged the step)."""

    task: str
    method: str
    metric: str
    steps: np.ndarray
    mean: np.ndarray
    low: np.ndarray
    high: np.ndarray
    n: np.ndarray


def mean_curve(task: str, method: str, metric: str,
               histories: Sequence[Sequence[tuple[int, float]]]) -> Curve:
    """Average ``(step, value)`` histories of several seeds step by step."""
    by_step: dict[int, list[float]] = {}
    for hist in histories:
        for step, value in hist:
            by_step.setdefault(int(step), []).append(float(value))
    steps = sorted(by_step)
    mean, low, high, n = [], [], [], []
    for step in steps:
        vals = by_step[step]
        if len(vals) >= 2:
            est = t_interval(vals)
            mean.append(est.mean)
            low.append(est.low)
            high.append(est.high)
        else:
            mean.append(vals[0])
            low.append(vals[0])
            high.append(vals[0])
        n.append(len(vals))
    return Curve(task, method, metric, np.array(steps, dtype=int), np.array(mean),
                 np.array(low), np.array(high), np.array(n, dtype=int))


def collect_curves(runs: RunSet, methods: Sequence[str] | None = None
                   ) -> tuple[list[Curve], dict[str, float]]:
    """Curves of every task × method of ``runs`` (finished or still training) and the
    dataset AR per task."""
    jobs = [j for j in runs.cells().values() if j.train_run is not None
            and (methods is None or j.method in methods)]
    curves: list[Curve] = []
    dataset_ar: dict[str, list[float]] = {}
    for task in runs.tasks:
        for method in runs.methods:
            group = [j for j in jobs if j.task == task and j.method == method]
            if not group:
                continue
            for metric, _ in METRICS.values():
                hists = [metric_history(runs.tracking_uri, j.run_id, metric) for j in group]
                if any(hists):
                    curves.append(mean_curve(task, method, metric, hists))
            for job in group:
                hist = metric_history(runs.tracking_uri, job.run_id, DATASET_AR)
                if hist:
                    dataset_ar.setdefault(task, []).append(hist[-1][1])
    return curves, {t: float(np.mean(v)) for t, v in dataset_ar.items()}


def plot_training_efficiency(curves: Sequence[Curve], dataset_ar: dict[str, float],
                             path_stem: Path, title: str | None = None) -> list[Path]:
    """AR (top row) and SR (bottom row) against step, one column per task; writes
    ``<path_stem>.png`` and ``.pdf``."""
    if not curves:
        raise ValueError("no training curves to plot: the runs logged no eval/roughness or "
                         "eval/success_rate history (set experiment.eval.every > 0)")
    tasks = list(dict.fromkeys(c.task for c in curves))
    fig, axes = plt.subplots(2, len(tasks), figsize=(4.2 * len(tasks), 6.0), squeeze=False,
                             sharex="col")
    for col, task in enumerate(tasks):
        for row, (metric, label) in enumerate(METRICS.values()):
            ax = axes[row, col]
            for c in (c for c in curves if c.task == task and c.metric == metric):
                color = COLORS.get(c.method)
                seeds = int(c.n.max())
                ax.plot(c.steps, c.mean, "-o", ms=3, color=color,
                        label=f"{method_label(c.method)} ({seeds} seed{'s' * (seeds > 1)})")
                if (c.n >= 2).any():
                    ax.fill_between(c.steps, c.low, c.high, color=color, alpha=0.2, lw=0)
            if row == 0 and task in dataset_ar:
                ax.axhline(dataset_ar[task], ls="--", color="k", lw=1, label="dataset AR")
            if row == 0:
                ax.set_title(task_label(task))
            else:
                ax.set_xlabel("training step")
                ax.set_ylim(-0.03, 1.03)
            ax.set_ylabel(label)
            ax.grid(alpha=0.3)
        axes[0, col].legend(fontsize=7)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return save_figure(fig, path_stem)


def write_curves_csv(curves: Sequence[Curve], path: Path) -> Path:
    """The plotted numbers: task, method, metric, step, mean, low, high, seeds."""
    path = Path(path)
    with path.open("w", newline="") as fh:
        out = csv.writer(fh)
        out.writerow(["task", "method", "metric", "step", "mean", "low", "high", "seeds"])
        for c in curves:
            for i, step in enumerate(c.steps):
                out.writerow([c.task, c.method, c.metric, int(step), f"{c.mean[i]:.6g}",
                              f"{c.low[i]:.6g}", f"{c.high[i]:.6g}", int(c.n[i])])
    return path
