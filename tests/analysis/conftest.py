"""A synthetic MLflow store with known values, shaped like hdiff-train/hdiff-eval's runs.

Sweep ``t1``: tasks maze2d_umaze, kuka_stack × methods diffuser, hgpmp × seeds 0, 1, 2.

* maze2d_umaze: all six jobs finished (success, velocity MAE and AR below);
* kuka_stack/diffuser: seeds 0, 1 finished (seed 0 only via the ``hdiff.sweep.t1`` tag of a
  run reused from sweep ``old``), seed 2 still training;
* kuka_stack/hgpmp: seed 0 finished, seed 1 trained but its evaluation FAILED, seed 2 never
  started.

Sweep ``abl``: maze2d_umaze/hgpmp, ``config.method.ky_scale`` in {0.5, 2.0} × seeds {0, 1},
plus one evaluation run without a training run (maze2d_umaze/diffuser, success 0.5).
The maze runs of ``t1`` also carry closed-loop metrics: success rate − 0.1 and
D4RL score 100 · success rate. Training curves: ``eval/roughness`` and
``eval/success_rate`` at steps 100, 200, 300 (the 10-task monitor), and the saved
training-efficiency points ``curve/<success>`` (maze: ``success_rate``, KUKA:
``executed_success_rate``, and its geometric ``success_rate`` 0.1 higher) and
``curve/roughness`` at steps 250, 500, 1000, 2000 (:data:`CURVE`, + 0.01 · seed).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

os.environ.setdefault("MLFLOW_DISABLE_TELEMETRY", "true")
os.environ.setdefault("MLFLOW_ENABLE_ARTIFACTS_PROGRESS_BAR", "false")

SUCCESS = {
    ("maze2d_umaze", "diffuser"): [0.40, 0.46, 0.52],
    ("maze2d_umaze", "hgpmp"): [0.80, 0.84, 0.88],
    ("kuka_stack", "diffuser"): [0.30, 0.34],
    ("kuka_stack", "hgpmp"): [0.70],
}
VELOCITY_MAE = {"diffuser": [0.20, 0.22, 0.24], "hgpmp": [0.07, 0.08, 0.09]}
DATASET_AR = {"maze2d_umaze": 0.033, "kuka_stack": 0.012}
STEPS = [100, 200, 300]
CURVE_STEPS = [250, 500, 1000, 2000]
#: per method: success and AR at CURVE_STEPS (seed s adds 0.01 · s)
CURVE = {"diffuser": ([0.1, 0.2, 0.3, 0.45], [0.4, 0.3, 0.2, 0.1]),
         "hgpmp": ([0.6, 0.8, 0.85, 0.86], [0.05, 0.04, 0.035, 0.034])}


def roughness_curve(method: str, seed: int) -> list[float]:
    base = 0.5 if method == "diffuser" else 0.1
    return [base / (k + 1) + 0.01 * seed for k in range(len(STEPS))]


def success_curve(method: str, seed: int) -> list[float]:
    top = 0.5 if method == "diffuser" else 0.9
    return [top * (k + 1) / len(STEPS) - 0.1 * seed for k in range(len(STEPS))]


def maze_plans(offset: float) -> dict[str, np.ndarray]:
    """3 straight plans of 16 steps whose velocities exceed the finite differences by
    ``offset`` · (0.5, 1, 1.5) on both axes: per-plan velocity MAE offset · (0.5, 1, 1.5),
    mean offset."""
    dt = 0.01
    t = np.arange(16)[:, None] * dt
    direction = np.array([[1.0, 0.5], [0.2, -0.4], [-0.3, 0.1]])
    starts = np.array([[-1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])
    positions = starts[:, None] + direction[:, None] * t[None]
    velocities = (np.repeat(direction[:, None], 16, axis=1)
                  + offset * np.array([0.5, 1.0, 1.5])[:, None, None])
    return {"positions": positions.astype(np.float32), "velocities": velocities.astype(np.float32),
            "starts": np.concatenate([starts, np.zeros((3, 2))], 1).astype(np.float32),
            "goals": positions[:, -1].astype(np.float32), "maze": np.array("umaze"),
            "dt": np.array(dt), "success": np.array([True, False, True])}


def kuka_plans() -> dict[str, np.ndarray]:
    rng = np.random.default_rng(0)
    blocks = np.zeros((2, 3, 7), np.float32)
    blocks[..., :3] = rng.uniform(-0.5, 0.5, (2, 3, 3))
    blocks[..., 2] = 0.02
    blocks[..., 6] = 1.0
    g, p = np.array([[0.5, 0, 0.1]] * 2), np.array([[0, 0.5, 0.2]] * 2)
    ee = np.zeros((2, 8, 3))
    ee[0, 2], ee[0, 5] = g[0], p[0]   # plan 0: at g when its flag rises, at p when it falls
    ee[1, 1], ee[1, 6] = g[1], p[1]   # plan 1: passes g and p, but not at its flag times
    return {"joints": rng.normal(0, 0.3, (2, 8, 7)).astype(np.float32),
            "flags": np.zeros((2, 8), np.float32), "blocks": blocks,
            "grasp_block": np.array([0, 1]), "release_block": np.array([2, 0]),
            "ee": ee.astype(np.float32), "grasp_point": g, "place_point": p,
            "grasp_t": np.array([2, 3]), "release_t": np.array([5, 5]),
            "grasp_ok": np.array([True, False]), "place_ok": np.array([True, False]),
            "grasp_dist": np.linalg.norm(ee[[0, 1], [2, 3]] - g, axis=-1).astype(np.float32),
            "grasp_tol": np.array(0.025), "place_tol": np.array(0.025),
            "success": np.array([True, False])}


CHAIN = np.stack([np.full((2, 16, 2), float(s)) for s in range(5)])  # (S=5, B=2, H=16, 2)


@dataclass
class Store:
    uri: str
    root: Path
    parent_run_id: str
    ids: dict[tuple, str]


def _write_artifacts(mlc, run_id: str, root: Path, plans: dict[str, np.ndarray],
                     chain: np.ndarray | None) -> None:
    from hdiff.tracking import log_denoising_chain, open_recording

    folder = root / "artifacts" / run_id
    folder.mkdir(parents=True)
    np.savez(folder / "plans.npz", **plans)
    mlc.log_artifact(run_id, str(folder / "plans.npz"))
    if chain is not None:
        with open_recording("synthetic", folder / "rollouts.rrd") as rec:
            log_denoising_chain(rec, "denoising", chain)
        mlc.log_artifact(run_id, str(folder / "rollouts.rrd"))


def _build(root: Path) -> Store:
    from mlflow import MlflowClient
    from mlflow.entities import Metric, Param

    uri = f"sqlite:///{root}/mlflow.db"
    mlc = MlflowClient(uri)
    exp = mlc.create_experiment("synthetic", artifact_location=(root / "art").as_uri())
    parent = mlc.create_run(exp, tags={"hdiff.sweep": "t1", "hdiff.role": "sweep"}).info.run_id
    ids: dict[tuple, str] = {}

    def job(task, method, seed, sweep_tags, rate=None, vel=None, ar=None, train_status=None,
            eval_status="FINISHED", params=None, artifacts=False):
        base = {"hdiff.task": task, "hdiff.method": method, "hdiff.seed": str(seed),
                "hdiff.scale": "cpu", **sweep_tags}
        train = mlc.create_run(exp, tags={**base, "hdiff.role": "lower",
                                          "mlflow.parentRunId": parent}).info.run_id
        p = {"experiment.eval.final_tasks": "100", "config.seed": str(seed),
             "config.task.dataset.seed": str(seed), "config.method.kind": method,
             "config/stats/dataset_roughness": str(0.03 + seed), **(params or {})}
        metrics = []
        for k, step in enumerate(STEPS):
            metrics += [Metric("eval/roughness", roughness_curve(method, seed)[k], 0, step),
                        Metric("eval/success_rate", success_curve(method, seed)[k], 0, step),
                        Metric("eval/dataset_roughness", DATASET_AR[task], 0, step)]
        success = "curve/success_rate" if task.startswith("maze2d") else \
            "curve/executed_success_rate"
        for k, step in enumerate(CURVE_STEPS):
            metrics += [Metric(success, CURVE[method][0][k] + 0.01 * seed, 0, step),
                        Metric("curve/roughness", CURVE[method][1][k] + 0.01 * seed, 0, step)]
            if not task.startswith("maze2d"):
                metrics.append(Metric("curve/success_rate",
                                      CURVE[method][0][k] + 0.1 + 0.01 * seed, 0, step))
        mlc.log_batch(train, metrics=metrics, params=[Param(k, v) for k, v in p.items()])
        ids[(task, method, seed, tuple(sorted((params or {}).items())))] = train
        if train_status is not None:
            if train_status != "RUNNING":
                mlc.set_terminated(train, train_status)
            return
        mlc.set_terminated(train)
        ev = mlc.create_run(exp, tags={**base, "hdiff.role": "eval",
                                       "mlflow.parentRunId": train}).info.run_id
        scores = {"eval/success_rate": rate, "eval/roughness": ar,
                  "eval/dataset_roughness": DATASET_AR[task]}
        if task.startswith("maze2d"):
            scores |= {"eval/velocity_mae": vel, "eval/n_success": round(rate * 100)}
            if "hdiff.sweep.t1" not in base and base.get("hdiff.sweep") == "t1":
                scores |= {"eval/closed_loop_success_rate": rate - 0.1,
                           "eval/normalized_score": 100 * rate}
        if task.startswith("kuka"):
            scores |= {"eval/success_rate_raw": rate - 0.05,
                       "eval/executed_success_rate": rate / 2,
                       "eval/executed_grasp_rate": 0.9}
        mlc.log_batch(ev, metrics=[Metric(k, v, 0, 0) for k, v in scores.items()
                                   if v is not None])
        if artifacts:
            plans = maze_plans(vel) if task.startswith("maze2d") else kuka_plans()
            chain = CHAIN if task.startswith("maze2d") else None
            _write_artifacts(mlc, ev, root, plans, chain)
        mlc.set_terminated(ev, eval_status)
        mlc.set_tag(train, "hdiff.eval_run", ev)

    t1 = {"hdiff.sweep": "t1"}
    for method in ("diffuser", "hgpmp"):
        for seed in range(3):
            job("maze2d_umaze", method, seed, t1, SUCCESS[("maze2d_umaze", method)][seed],
                VELOCITY_MAE[method][seed], 0.05 + 0.01 * seed, artifacts=seed == 0)
    job("kuka_stack", "diffuser", 0, {"hdiff.sweep": "old", "hdiff.sweep.t1": "1"}, 0.30,
        ar=0.02, artifacts=True)
    job("kuka_stack", "diffuser", 1, t1, 0.34, ar=0.03)
    job("kuka_stack", "diffuser", 2, t1, train_status="RUNNING")
    job("kuka_stack", "hgpmp", 0, t1, 0.70, ar=0.01, artifacts=True)
    job("kuka_stack", "hgpmp", 1, t1, 0.75, ar=0.01, eval_status="FAILED")

    abl = {"hdiff.sweep": "abl"}
    rates = {("0.5", 0): 0.60, ("0.5", 1): 0.70, ("2.0", 0): 0.20, ("2.0", 1): 0.30}
    for (scale, seed), rate in rates.items():
        job("maze2d_umaze", "hgpmp", seed, abl, rate, 0.1 * seed + float(scale),
            0.04, params={"config.method.ky_scale": scale, "config.method.gp.qc": "1.0"})
    solo = mlc.create_run(exp, tags={"hdiff.task": "maze2d_umaze", "hdiff.method": "diffuser",
                                     "hdiff.seed": "0", "hdiff.scale": "cpu",
                                     "hdiff.role": "eval", **abl}).info.run_id
    mlc.log_batch(solo, metrics=[Metric("eval/success_rate", 0.5, 0, 0)])
    mlc.set_terminated(solo)
    return Store(uri, root, parent, ids)


@pytest.fixture(scope="session")
def store(tmp_path_factory) -> Store:
    """The synthetic store (built once: a fresh DB costs ~3 s of migrations)."""
    return _build(tmp_path_factory.mktemp("analysis-store"))
