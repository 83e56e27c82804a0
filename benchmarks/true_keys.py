"""Which part limits a hierarchical planner: its keys, or its lower network.

Every Maze2D evaluation task is a held-out window of the data (``conditions["reference"]``),
so its true key states are known: the window's own states at the key times C.  For each
finished KeyCond / hgpmp / gp_mean run of a sweep (``--methods``, ``--seeds``; an
ablation's runs with ``--ablations``, named ``<method>-<ablation>``), the same
evaluation tasks are planned twice through :func:`hdiff.pipeline.evaluate.plan_tasks`:

* **learned keys**: the run's own upper level, sampled with the run's seed, as in its
  final evaluation (so this row reproduces Table I);
* **true keys**: the windows' own waypoints in place of the upper level's
  (:class:`TrueKeys`), with the K_y the lower level was trained with (its upper level's
  calibration; a lower level with exact keys could trust them more, which would only
  move ξ nearer the truth).

Each plan is scored under the task's strict rule, and so is ξ, the GP posterior mean of
the same keys (eq. 8; gp_mean's plan, no network call): the network's success against
ξ's, won / lost plan by plan, the rms distance of plan and ξ to the true window, and the
plan's distance from ξ.  The data column scores the windows themselves (the ceiling
under the rule), and the plans are split by it: those that fail where their window
passes, and those that succeed where it fails.  With true keys, whatever hgpmp loses
against ξ is the lower network's; what ξ loses between true and learned keys is the
upper level's.

Writes ``true_keys.md``, ``true_keys.csv`` and every plan set (``plans/<task>/<method>/
seed<k>_<keys>.npz``, with ``prior_positions`` = ξ) to ``--out``, and the numbers to an
MLflow run (experiment ``hdiff-bench``).

Run: ``hdiff-bench true_keys --sweep mazes --scale cpu --tasks maze2d_umaze maze2d_medium
--seeds 0 1 2 --out results/cpu/true_keys``.
"""

from __future__ import annotations

import argparse
import csv
import os
from pathlib import Path

import numpy as np
from omegaconf import OmegaConf
from torch import nn

from analysis.paper import method_label, order_methods, order_tasks
from analysis.runs import load_runs
from hdiff.pipeline.evaluate import plan_tasks
from hdiff.pipeline.evaluate_run import load_with_upper
from hdiff.planners import checkpoints
from hdiff.tasks.maze2d import metrics
from hdiff.tracking import client, get_or_create_experiment, log_file, log_metrics

KEY_SOURCES = ("learned", "true")
COLUMNS = ["task", "method", "seed", "keys", "n_tasks", "success", "xi_success", "won",
           "lost", "plan_truth_rms", "xi_truth_rms", "plan_xi_rms", "keys_in_wall",
           "data_success", "fail_window_ok", "xi_fail_window_ok", "ok_window_fails",
           "xi_ok_window_fails"]


class TrueKeys(nn.Module):
    """An upper level that returns each evaluation task's true waypoints: the states of
    its reference window at the key times; ``calibration`` is the replaced upper level's,
    so the lower level's K_y stays the one it was trained with."""

    name = "true_keys"

    def __init__(self, task, conditions: dict[str, np.ndarray], calibration):
        super().__init__()
        if "reference" not in conditions:
            raise ValueError(f"task {task.name} gives no reference windows with its "
                             "evaluation tasks, so their true keys are unknown; "
                             "hdiff-bench true_keys runs on Maze2D.")
        self.task, self.diffusion = task, None
        self.conditions = conditions
        self.config = {"task": {"name": task.cfg.name}, "calibration": calibration}

    @property
    def calibration(self):
        return self.config["calibration"]

    def sample(self, upper_cond: np.ndarray, generator=None, sample_steps=None, eta=1.0):
        if not np.array_equal(np.asarray(upper_cond), self.conditions["upper_cond"]):
            raise ValueError("TrueKeys was built for other evaluation tasks; plan the "
                             "conditions it was given (no select_n: it repeats them).")
        times = self.task.spec.times[1:-1]
        return np.asarray(self.conditions["reference"][:, times], np.float32)


def rms(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Per plan sqrt(mean_t |a_t − b_t|²) of (B, H, 2) positions."""
    return np.sqrt(((a - b) ** 2).sum(-1).mean(-1))


def success(task, plans: dict[str, np.ndarray], positions: np.ndarray) -> np.ndarray:
    """Per plan: the task's strict rule (:func:`metrics.success`) on ``positions``."""
    ev = task.cfg.eval
    return metrics.success({**plans, "positions": positions}, float(ev.goal_tolerance),
                           float(ev.collision_tolerance))


def measure(planner, conditions, seed: int, keys: str) -> tuple[dict, dict]:
    """(row, plans) of ``planner`` on ``conditions`` with ``keys`` (see the docstring)."""
    task = planner.task
    plans = plan_tasks(planner, conditions, seed=seed)["plans"]
    truth = conditions["reference"][..., :2]
    ok = success(task, plans, plans["positions"])
    data = success(task, plans, truth)
    row = {"keys": keys, "n_tasks": len(ok), "success": float(ok.mean()),
           "plan_truth_rms": float(rms(plans["positions"], truth).mean()),
           "keys_in_wall": float(task.score(plans, closed_loop=False)["waypoint_collision_rate"]),
           "data_success": float(data.mean()), "fail_window_ok": int((~ok & data).sum()),
           "ok_window_fails": int((ok & ~data).sum())}
    if "prior_positions" in plans:
        xi = plans["prior_positions"]
        xi_ok = success(task, plans, xi)
        row.update(xi_success=float(xi_ok.mean()), won=int((ok & ~xi_ok).sum()),
                   lost=int((~ok & xi_ok).sum()),
                   xi_truth_rms=float(rms(xi, truth).mean()),
                   plan_xi_rms=float(rms(plans["positions"], xi).mean()),
                   xi_fail_window_ok=int((~xi_ok & data).sum()),
                   xi_ok_window_fails=int((xi_ok & ~data).sum()))
    return row, plans


def cell(row: dict, key: str, fmt: str) -> str:
    value = row.get(key)
    return "—" if value is None else format(value, fmt)


def write(rows: list[dict], args, uri: str, source: str) -> list[Path]:
    out = args.out
    with (out / "true_keys.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=COLUMNS)
        w.writeheader()
        w.writerows({k: r.get(k) for k in COLUMNS} for r in rows)
    lines = [f"### The lower levels with learned and with true keys ({source})", "",
             f"{rows[0]['n_tasks']} evaluation tasks, open loop, strict rule; ξ: the GP "
             "mean of the same keys (gp_mean's plan); won / lost: plans the network gets "
             "right and ξ wrong, and the reverse; rms in maze units (positions); true keys: "
             "each task's own window at the key times, K_y as trained.", "",
             "| task | method | seed | keys | success | ξ success | won / lost | plan − truth "
             "rms | ξ − truth rms | plan − ξ rms | keys in wall | data | fails where the "
             "window passes: plan / ξ | succeeds where the window fails: plan / ξ |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        wl = "—" if r.get("won") is None else f"{r['won']} / {r['lost']}"
        lines.append(f"| {r['task']} | {method_label(r['method'])} | {r['seed']} | "
                     f"{r['keys']} | {r['success']:.2f} | {cell(r, 'xi_success', '.2f')} | "
                     f"{wl} | {r['plan_truth_rms']:.3f} | {cell(r, 'xi_truth_rms', '.3f')} | "
                     f"{cell(r, 'plan_xi_rms', '.3f')} | {r['keys_in_wall']:.2f} | "
                     f"{r['data_success']:.2f} | {r['fail_window_ok']} / "
                     f"{r.get('xi_fail_window_ok', '—')} | {r['ok_window_fails']} / "
                     f"{r.get('xi_ok_window_fails', '—')} |")
    (out / "true_keys.md").write_text("\n".join(lines) + "\n")
    mlc = client(uri)
    exp = get_or_create_experiment("hdiff-bench", uri)
    run = mlc.create_run(exp, run_name="true_keys", tags={
        "hdiff.role": "bench", "hdiff.source": source, "hdiff.scale": args.scale}).info.run_id
    log_metrics(mlc, run, {
        f"true_keys/{r['task']}/{r['method'].replace('+', '.')}/s{r['seed']}/{r['keys']}/{k}":
        float(r[k]) for r in rows for k in COLUMNS[5:] if r.get(k) is not None})
    files = [out / "true_keys.csv", out / "true_keys.md"]
    for path in files:
        log_file(mlc, run, path)
    mlc.set_terminated(run)
    print(f"wrote {files[1]} and {files[0]}; MLflow run {run}")
    return files


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sweep", default="mazes")
    p.add_argument("--experiment", default=None,
                   help="read the runs of this MLflow experiment instead of --sweep")
    p.add_argument("--tasks", nargs="+", default=["maze2d_umaze", "maze2d_medium",
                                                   "maze2d_large"])
    p.add_argument("--methods", nargs="+", default=["diffuser_keycond", "hgpmp"],
                   help="hierarchical methods: diffuser_keycond, hgpmp, gp_mean")
    p.add_argument("--ablations", nargs="+", default=["none"],
                   help="the runs of these ablations (hdiff.ablation; none: the plain "
                        "method), named <method>-<ablation> as in runs.csv")
    p.add_argument("--seeds", nargs="+", default=["0"])
    p.add_argument("--scale", default="cpu")
    p.add_argument("--tracking-uri", default=None)
    p.add_argument("--runs-dir", default="runs")
    p.add_argument("--n-tasks", type=int, default=100)
    p.add_argument("--out", type=Path, default=Path("results/cpu/true_keys"))
    args = p.parse_args(argv)
    os.environ.setdefault("MLFLOW_DISABLE_TELEMETRY", "true")
    sweep = None if args.experiment else args.sweep
    runs = load_runs(args.tracking_uri, sweep=sweep, experiment=args.experiment,
                     scale=args.scale, tasks=args.tasks, seeds=args.seeds)
    jobs = {}     # per (task, method[-ablation], seed) the newest finished training run
    for job in sorted((j for j in runs.jobs if j.finished and j.train_run is not None
                       and j.method in args.methods and j.task in args.tasks
                       and j.seed in args.seeds), key=lambda j: j.start_time):
        ablation = job.train_run.data.tags.get("hdiff.ablation", "none")
        if ablation in args.ablations:
            name = job.method if ablation == "none" else f"{job.method}-{ablation}"
            jobs[job.task, name, job.seed] = job
    if not jobs:
        raise SystemExit(f"hdiff-bench true_keys: {runs.source} has no finished run of "
                         f"{args.methods} (ablations {args.ablations}) on {args.tasks}, seeds "
                         f"{args.seeds}; train them "
                         "first or check --sweep/--scale/--tracking-uri.")
    cfg = OmegaConf.create({"runs_dir": args.runs_dir, "tracking_uri": runs.tracking_uri,
                            "upper_run": None, "expect_task": None})
    args.out.mkdir(parents=True, exist_ok=True)
    rows = []
    tasks = order_tasks(list({t for t, _, _ in jobs}))
    methods = order_methods(list({m for _, m, _ in jobs}))
    for (task, method, seed), job in sorted(jobs.items(), key=lambda kv: (
            tasks.index(kv[0][0]), methods.index(kv[0][1]), kv[0][2])):
        planner = load_with_upper(job.run_id, cfg)
        if not planner.needs_upper:
            raise SystemExit(f"{method} has no keys to replace; pass hierarchical methods.")
        conditions = planner.task.eval_conditions(args.n_tasks)
        learned = planner.upper
        for keys in KEY_SOURCES:
            if keys == "true":
                checkpoints.attach_upper(planner, TrueKeys(planner.task, conditions,
                                                           learned.calibration))
            row, plans = measure(planner, conditions, int(seed), keys)
            row.update(task=task, method=method, seed=seed)
            rows.append(row)
            folder = args.out / "plans" / task / method
            folder.mkdir(parents=True, exist_ok=True)
            np.savez_compressed(folder / f"seed{seed}_{keys}.npz", **plans)
            print(f"{task} {method} s{seed} {keys:>7} keys: success {row['success']:.2f}, "
                  f"ξ {cell(row, 'xi_success', '.2f')}, won/lost {row.get('won', '—')}/"
                  f"{row.get('lost', '—')}, plan − truth {row['plan_truth_rms']:.3f}, "
                  f"ξ − truth {cell(row, 'xi_truth_rms', '.3f')}", flush=True)
    write(rows, args, runs.tracking_uri, runs.source)


if __name__ == "__main__":
    main()
