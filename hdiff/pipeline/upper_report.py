"""The trained upper level on held-out windows: its errors, and K_y calibrated from them.

After the upper level trains, it samples ``samples_per_window`` key sets for each of
``n_windows`` random windows of the task's ``val`` split (never trained on).  The task
(:meth:`hdiff.tasks.base.Task.upper_report`) turns them into ``upper/*`` metrics and a
calibration: the mean squared error of the samples against the windows' true key
states, per key index and dimension.  That error, not the samples' spread, is what K_y
means (the variance of an observation Y around the true trajectory), and it includes
the spread: E‖ŷ − y‖² = ‖E ŷ − y‖² + tr Cov ŷ.  The calibration is stored in the upper
level's model file (``config["calibration"]``) and as ``calibration.json`` in its run,
so every lower level trained or evaluated with this upper level uses it.

Where the task can say which training windows pose nearly the same task
(``Task.neighbour_features``: Maze2D), the calibration also holds ``nearest``: the error
of each sample against the nearest key set the data demonstrates for that task (the
window's own or one of its :data:`NEIGHBOURS` nearest training windows'), which leaves
out the choice among routes the data itself makes (``method.ky_reference = nearest``).
Each calibration holds the mean-square estimate and, under ``median``, the Gaussian that
fits the bulk of the errors (``method.ky_estimator = median``,
:func:`hdiff.tasks.maze2d.metrics.median_variance`).
"""

from __future__ import annotations

import json
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import torch
from omegaconf import DictConfig

from hdiff.planners.stats import sample_items
from hdiff.tracking import log_file, log_metrics

#: training windows searched for demonstrated key sets, and neighbours kept per task
NEIGHBOUR_POOL, NEIGHBOURS = 60000, 64


def assess_upper(upper, data_dir: Path, n_windows: int = 1000, samples_per_window: int = 4,
                 seed: int = 0, sample_steps: int | None = None, eta: float = 1.0,
                 neighbours: bool = True) -> tuple[dict[str, float], dict[str, Any] | None]:
    """(metrics, calibration) of ``upper`` on held-out windows (see the module docstring),
    sampled with its full chain or ``sample_steps`` DDIM calls of noise scale ``eta``;
    ``neighbours=False`` leaves out the nearest-demonstration figures and calibration."""
    items = sample_items(upper.task.dataset(Path(data_dir), "val"), n_windows, seed)
    n = len(items["upper_cond"])
    cond = np.repeat(items["upper_cond"], samples_per_window, axis=0)
    gen = torch.Generator().manual_seed(seed)
    flat = upper.sample(cond, gen, sample_steps=sample_steps, eta=eta)
    samples = flat.reshape(n, samples_per_window, *flat.shape[1:])
    metrics, calibration = upper.task.upper_report(samples, items)
    features = upper.task.neighbour_features
    if neighbours and calibration is not None and features(items["upper_cond"]) is not None:
        demos = demonstrated_keys(upper.task, Path(data_dir), items["upper_cond"], seed)
        more, calibration["nearest"] = upper.task.nearest_calibration(samples, items, demos)
        metrics.update(more)
    return metrics, calibration


def demonstrated_keys(task, data_dir: Path, cond: np.ndarray, seed: int = 0) -> np.ndarray:
    """(B, k, *target) the key sets of the :data:`NEIGHBOURS` training windows whose task
    vectors are nearest to each of ``cond`` (in ``task.neighbour_features``; a pool of
    :data:`NEIGHBOUR_POOL` random training windows): the key sets the data demonstrates
    for (nearly) the same task."""
    from scipy.spatial import cKDTree

    pool = sample_items(task.dataset(Path(data_dir), "train"), NEIGHBOUR_POOL, seed + 1)
    k = min(NEIGHBOURS, len(pool["upper_cond"]))
    _, idx = cKDTree(task.neighbour_features(pool["upper_cond"])).query(
        task.neighbour_features(cond), k=k)
    return pool["upper_target"][np.asarray(idx).reshape(len(cond), k)]


def report_size(cfg: DictConfig) -> tuple[int, int]:
    """(held-out windows, key sets per window) of ``experiment.upper.report``."""
    rep = cfg.experiment.upper.get("report", {})
    return int(rep.get("n_windows", 1000)), int(rep.get("samples_per_window", 4))


def curve_metrics(upper, data_dir: Path, n_windows: int, samples_per_window: int,
                  seed: int) -> dict[str, float]:
    """``upper_curve/<metric>``: the summary figures of :func:`assess_upper` (no per-key
    errors, no neighbour search) on the same held-out windows and sampler seed as the
    final report, for the upper level's budget curve (``experiment.upper.report.every``)."""
    metrics, _ = assess_upper(upper, data_dir, n_windows, samples_per_window, seed,
                              neighbours=False)
    return {f"upper_curve/{k}": v for k, v in metrics.items() if "_error_" not in k}


def report_upper(upper, cfg: DictConfig, mlc, run_id: str) -> None:
    """Assess ``upper``, log ``upper/*`` metrics and ``calibration.json`` to its run and
    keep the calibration in its config (exported with the model)."""
    n_windows, per_window = report_size(cfg)
    print(f"[hdiff] measuring the upper level on {n_windows} held-out windows, {per_window} "
          "key sets each ...", flush=True)
    metrics, calibration = assess_upper(upper.eval(), Path(cfg.data_dir), n_windows,
                                        per_window, int(cfg.seed))
    upper.config["calibration"] = calibration
    log_metrics(mlc, run_id, {f"upper/{k}": v for k, v in metrics.items()}, step=0)
    if calibration is not None:
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / "calibration.json"
            path.write_text(json.dumps(calibration, indent=1))
            log_file(mlc, run_id, path)
    print("[hdiff] upper level on held-out windows: "
          + ", ".join(f"{k}={v:.3g}" for k, v in metrics.items() if "_error_" not in k))


def complete_calibration(upper, model: Path, cfg: DictConfig, run_id: str) -> None:
    """Add the ``nearest`` and ``median`` calibrations and the ``errors`` sets to a trained
    upper level measured before they existed: measure them on the same held-out windows,
    keep them in ``upper``, and rewrite its model file (the same weights) and
    ``calibration.json`` in its run."""
    cal = upper.config.get("calibration")
    if cal is None or ("nearest" in cal and "median" in cal["nearest"]
                       and "errors" in cal["nearest"]):
        return
    from hdiff.planners import checkpoints
    from hdiff.tracking import client, resolve_tracking_uri

    n_windows, per_window = report_size(cfg)
    print(f"[hdiff] adding the nearest-key, median and error-set calibrations to upper run "
          f"{run_id} ({n_windows} held-out windows) ...", flush=True)
    _, fresh = assess_upper(upper.eval(), Path(cfg.data_dir), n_windows, per_window,
                            int(cfg.seed))
    if fresh is None or "nearest" not in fresh:
        return
    cal.update({key: fresh[key] for key in ("median", "nearest", "errors")})
    checkpoints.export(upper, Path(model))
    mlc = client(resolve_tracking_uri(cfg.tracking_uri))
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "calibration.json"
        path.write_text(json.dumps(cal, indent=1))
        log_file(mlc, run_id, path)


def rule_upper(rule: str, task, data_dir: Path, cfg: DictConfig):
    """The rule ``rule`` of ``task`` as an upper level, its K_y calibrated on the same
    held-out windows as a learned one's (one key set each: the rule is deterministic);
    returns it and its ``upper/*`` metrics."""
    from hdiff.planners.rule_upper import RuleUpper

    upper = RuleUpper(task, rule)
    n_windows = int(cfg.experiment.upper.get("report", {}).get("n_windows", 1000))
    print(f"[hdiff] key states from the rule {rule!r}: calibrating K_y on {n_windows} "
          "held-out windows ...", flush=True)
    metrics, calibration = assess_upper(upper, Path(data_dir), n_windows, 1, int(cfg.seed))
    upper.config["calibration"] = calibration
    print(f"[hdiff] rule {rule!r} on held-out windows: "
          + ", ".join(f"{k}={v:.3g}" for k, v in metrics.items() if "_error_" not in k))
    return upper, metrics
