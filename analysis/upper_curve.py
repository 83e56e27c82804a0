"""The upper levels' budget curves on held-out windows (``upper_curve/*``).

``hdiff-train`` with ``experiment.upper.report.every = N`` logs, every N steps and after
the last, the upper level's held-out summary (:func:`hdiff.pipeline.upper_report.
curve_metrics`). Here each learned upper level of the run set (found through its lower
levels' ``hdiff.upper_run`` tag, each once however many lower levels share it) gives one
curve per task and seed: the share of key sets with a waypoint in a wall and of polylines
crossing a wall, each beside the data's own rate (a floor), and the position error as a
fraction of the straight line's (the done-when of issue 19 asks for at most 10 % and 0.5).
Outputs: ``upper_curve.md/.tex`` (one row per logged step), ``upper_curve.csv`` and the
figure ``upper_curve.png/.pdf``.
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
from analysis.paper import task_label  # noqa: E402
from analysis.runs import RunSet, metric_history, seed_key  # noqa: E402
from analysis.tables import Table  # noqa: E402
from hdiff.planners.rule_upper import is_rule  # noqa: E402
from hdiff.tracking import TAG  # noqa: E402

#: the logged figures a curve reads (``upper_curve/<name>``)
NAMES = ("waypoint_collision_rate", "data_waypoint_collision_rate", "segment_collision_rate",
         "data_segment_collision_rate", "pos_error", "line_error")
#: figure panel -> (curve, the data's floor or None, axis label)
PANELS = (("waypoint_collision_rate", "data_waypoint_collision_rate",
           "sets with a waypoint in a wall"),
          ("segment_collision_rate", "data_segment_collision_rate",
           "polylines crossing a wall"),
          ("pos_ratio", None, "position error / straight line's"))


@dataclass
class UpperCurve:
    """One upper level's logged figures at each step (NaN where a step lacks one)."""

    task: str
    seed: str
    upper_run: str
    steps: np.ndarray
    values: dict[str, np.ndarray]

    @property
    def pos_ratio(self) -> np.ndarray:
        return self.values["pos_error"] / self.values["line_error"]

    def series(self, name: str) -> np.ndarray:
        return self.pos_ratio if name == "pos_ratio" else self.values[name]


def collect_upper_curves(runs: RunSet) -> list[UpperCurve]:
    """The curve of every learned upper level the run set's lower levels were trained with
    (finished or still training), by task and seed."""
    found: dict[str, tuple[str, str]] = {}
    for job in runs.cells().values():
        tags = job.train_run.data.tags if job.train_run is not None else {}
        upper = tags.get(f"{TAG}upper_run")
        if upper and not is_rule(upper):
            found.setdefault(upper, (job.task, job.seed))
    curves = []
    for upper, (task, seed) in found.items():
        hists = {name: dict(metric_history(runs.tracking_uri, upper, f"upper_curve/{name}"))
                 for name in NAMES}
        steps = sorted(set().union(*hists.values()))
        if not steps:
            continue
        values = {name: np.array([h.get(s, np.nan) for s in steps], float)
                  for name, h in hists.items()}
        curves.append(UpperCurve(task, seed, upper, np.array(steps, int), values))
    return sorted(curves, key=lambda c: (c.task, seed_key(c.seed)))


def upper_curve_table(curves: Sequence[UpperCurve]) -> Table:
    rows, records = [], []
    for c in curves:
        for k, step in enumerate(c.steps):
            rec = {"task": c.task, "seed": c.seed, "upper_run": c.upper_run,
                   "step": int(step), **{n: float(v[k]) for n, v in c.values.items()},
                   "pos_ratio": float(c.pos_ratio[k])}
            records.append(rec)
            rows.append([task_label(c.task), c.seed, f"{int(step):,}",
                         f"{100 * rec['waypoint_collision_rate']:.1f} %",
                         f"{100 * rec['segment_collision_rate']:.1f} %",
                         f"{rec['pos_error']:.2f} ({rec['pos_ratio']:.2f})"])
    notes = ["Upper level's held-out figures logged during training "
             "(experiment.upper.report.every): the final report's windows and sampler seed; "
             "the last step's row is its final report."]
    for c in curves:
        notes.append(f"{task_label(c.task)} s{c.seed}: the data's own waypoints "
                     f"{100 * np.nanmean(c.values['data_waypoint_collision_rate']):.1f} % in "
                     f"a wall, polylines "
                     f"{100 * np.nanmean(c.values['data_segment_collision_rate']):.1f} %; "
                     f"straight line {np.nanmean(c.values['line_error']):.2f}.")
    return Table("upper_curve", "Upper level over training, held-out windows",
                 ["Task", "Seed", "Step", "Sets with a waypoint in a wall",
                  "Polylines crossing a wall", "Position error (/ line)"],
                 rows, notes, records)


def plot_upper_curves(curves: Sequence[UpperCurve], path_stem: Path) -> list[Path]:
    """One column per task, one row per :data:`PANELS` entry, one line per seed."""
    tasks = list(dict.fromkeys(c.task for c in curves))
    fig, axes = plt.subplots(len(PANELS), len(tasks), figsize=(4.2 * len(tasks), 8.0),
                             squeeze=False, sharex="col")
    for col, task in enumerate(tasks):
        for row, (name, floor, label) in enumerate(PANELS):
            ax = axes[row, col]
            for c in (c for c in curves if c.task == task):
                line, = ax.plot(c.steps, c.series(name), "-o", ms=3, label=f"seed {c.seed}")
                if floor is not None:
                    ax.axhline(np.nanmean(c.values[floor]), ls="--", lw=1,
                               color=line.get_color(), label=f"data's own (seed {c.seed})")
            ax.set_ylabel(label)
            ax.set_ylim(bottom=0)
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7)
        axes[0, col].set_title(task_label(task))
        axes[-1, col].set_xlabel("upper-level training step")
    fig.tight_layout()
    return save_figure(fig, path_stem)


def write_upper_curves(runs: RunSet, out_dir: Path) -> tuple[list[Path], list[str], Table | None]:
    """(files, notes, table) of the run set's upper-level curves; none: a note."""
    curves = collect_upper_curves(runs)
    if not curves:
        return [], ["Upper-level curve skipped: no upper level of these runs logged "
                    "upper_curve/* (train with experiment.upper.report.every > 0)."], None
    table = upper_curve_table(curves)
    path = Path(out_dir) / "upper_curve.csv"
    columns = ["task", "seed", "upper_run", "step", *NAMES, "pos_ratio"]
    with path.open("w", newline="") as fh:
        out = csv.DictWriter(fh, fieldnames=columns)
        out.writeheader()
        out.writerows(table.records)
    return [path, *plot_upper_curves(curves, Path(out_dir) / "upper_curve")], [], table
