"""Dataset statistics a planner is built from: normaliser bounds, key count, calibrated Qc.

They are computed once before training and saved in the model's hyperparameters, so a
checkpoint plans without its dataset.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from hdiff.gp.calibrate import extend_orders, fit_qc
from hdiff.tasks import Task


def sample_items(dataset, n: int, seed: int) -> dict[str, np.ndarray]:
    """Stack up to ``n`` random items of a window dataset."""
    rng = np.random.default_rng(seed)
    idx = rng.choice(len(dataset), size=min(n, len(dataset)), replace=False)
    items = [dataset[int(i)] for i in idx]
    return {k: torch.stack([torch.as_tensor(it[k]) for it in items]).numpy() for k in items[0]}


def dataset_stats(task: Task, dataset, method: dict[str, Any], n: int = 4096,
                  seed: int = 0) -> dict[str, Any]:
    if len(dataset) == 0:
        raise ValueError("the dataset holds no training windows; generate more data "
                         "(hdiff-datagen) or lower the horizon.")
    s = sample_items(dataset, n, seed)
    if not np.all(s["key_var"] > 0):
        raise ValueError("the task's key-state variances K_y must be > 0 (got "
                         f"{float(s['key_var'].min())}); fix the task config's key variances "
                         "(1e-6 for a near-hard constraint, inf for an unobserved element).")
    traj, upper = s["traj"], s["upper_target"]
    upper_seq = upper[..., None] if upper.ndim == 2 else upper
    stats: dict[str, Any] = {
        "traj_min": traj.min(axis=(0, 1)).tolist(), "traj_max": traj.max(axis=(0, 1)).tolist(),
        "upper_min": upper_seq.min(axis=(0, 1)).tolist(),
        "upper_max": upper_seq.max(axis=(0, 1)).tolist(),
        "upper_shape": list(upper.shape[1:]),
        "cond_min": s["upper_cond"].min(axis=0).tolist(),
        "cond_max": s["upper_cond"].max(axis=0).tolist(),
        "n_keys": int(s["key_times"].shape[1]),
    }
    gp = method.get("gp")
    if gp is not None:
        stats["qc"] = calibrated_qc(task, traj, gp)
    return stats


def calibrated_qc(task: Task, traj: np.ndarray, gp: dict[str, Any]) -> list[float]:
    """``gp.qc``: a number (or per-dof list) as given, or ``auto`` for the ML estimate."""
    if gp["qc"] != "auto":
        qc = np.broadcast_to(np.asarray(gp["qc"], dtype=np.float64), (task.dof,))
        return qc.tolist()
    orders = {"constant_velocity": 2, "constant_acceleration": 3}[gp["model"]]
    states = extend_orders(traj[..., : orders * task.dof], task.dt, task.dof, orders)
    return (fit_qc(states, task.dt, task.dof, gp["model"]) * float(gp.get("qc_scale", 1.0))
            ).tolist()
