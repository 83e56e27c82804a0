"""How many key states a maze's horizon needs, measured without any learned part.

For each key count n (``--n-waypoints``), the true states of held-out windows (the
``val`` split, never trained on; windows whose start and end are at least
``eval.min_distance`` apart, as the evaluation tasks are) at the fixed key times
C = round(linspace(0, H-1, n + 2)) are handed to the GP prior as soft observations with
the task's fixed K_y, and the posterior mean ξ (eq. 8) is scored as a plan under the
task's strict rule.  This is the best any key-conditioned lower level can start from
with perfect keys: success rises with n until the keys are dense enough that ξ no longer
cuts corners between them.  Beside it: the share of key sets whose polyline start → keys
→ goal crosses a wall, and the data's own windows scored as plans (the ceiling).

More keys make the upper level's target longer, so the setting to pick is the smallest n
whose ξ success is within ``--tolerance`` of the best n's (printed as ``pick``).

Run: ``hdiff-bench key_density --tasks maze2d_umaze maze2d_medium maze2d_large
--n-waypoints 4 8 12 16 24 32 --data-dir data --out results/cpu/key_density``.
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from hdiff.pipeline.config import lower_config
from hdiff.planners.gp_mean import GPMean
from hdiff.planners.stats import dataset_stats, sample_items
from hdiff.tasks import get_task
from hdiff.tasks.maze2d.metrics import SEGMENT_SPACING, max_penetration

CONF = Path(__file__).resolve().parents[1] / "conf"


def compose_task(task: str, n_waypoints: int, data_dir: str):
    with initialize_config_dir(config_dir=str(CONF), version_base=None):
        return compose("train", overrides=[f"task={task}", "method=gp_mean", "experiment=cpu",
                                           "ablation=fixed_ky", f"data_dir={data_dir}",
                                           f"task.n_waypoints={n_waypoints}"])


def heldout(task, data_dir: Path, n: int, seed: int) -> dict[str, np.ndarray]:
    """``n`` val windows at least ``eval.min_distance`` apart, as evaluation conditions."""
    items = sample_items(task.dataset(data_dir, "val"), 4 * n, seed)
    traj = items["traj"]
    far = np.linalg.norm(traj[:, -1, :2] - traj[:, 0, :2], axis=-1) >= float(
        task.cfg.eval.min_distance)
    keep = np.flatnonzero(far)[:n]
    if len(keep) < n:
        raise ValueError(f"only {len(keep)} of {n} held-out windows are far enough apart; "
                         "lower --n-windows")
    sub = {k: v[keep] for k, v in items.items()}
    return {"upper_cond": sub["upper_cond"], "inpaint_mask": sub["inpaint_mask"],
            "inpaint_values": sub["inpaint_values"], "starts": sub["traj"][:, 0],
            "goals": sub["traj"][:, -1, :2], "reference": sub["traj"]}


def measure(task_name: str, n_wp: int, data_dir: Path, n: int, seed: int) -> dict:
    cfg = compose_task(task_name, n_wp, str(data_dir))
    task = get_task(cfg.task)
    train = task.dataset(data_dir, "train")
    stats = dataset_stats(task, train, OmegaConf.to_container(cfg.method, resolve=True))
    planner = GPMean(lower_config(cfg, stats)).eval()
    cond = heldout(task, data_dir, n, seed)
    ref = cond["reference"]
    times = task.spec.times
    keys = task.keys_from_upper(ref[:, times[1:-1]], cond)
    out = planner.plan(cond, {k: np.asarray(v) for k, v in keys.items()}, None)
    xi = task.make_plans(out["traj"].cpu().numpy(), cond, {})
    data = task.make_plans(ref, cond, {})
    points = ref[:, times, :2]
    return {"task": task_name, "n_waypoints": n_wp, "gap_steps": float(np.diff(times).mean()),
            "xi_success": task.score(xi, closed_loop=False)["success_rate"],
            "data_success": task.score(data, closed_loop=False)["success_rate"],
            "key_polyline_in_wall": float((max_penetration(task.maze, points, SEGMENT_SPACING)
                                           > float(task.cfg.eval.collision_tolerance)).mean()),
            "n_windows": n}


def pick(rows: list[dict], tolerance: float) -> int:
    best = max(r["xi_success"] for r in rows)
    return min(r["n_waypoints"] for r in rows if r["xi_success"] >= best - tolerance)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--tasks", nargs="+", default=["maze2d_umaze", "maze2d_medium",
                                                   "maze2d_large"])
    p.add_argument("--n-waypoints", nargs="+", type=int, default=[4, 8, 12, 16, 24, 32])
    p.add_argument("--n-windows", type=int, default=500)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--tolerance", type=float, default=0.02,
                   help="pick the fewest keys within this success of the best count")
    p.add_argument("--data-dir", default="data")
    p.add_argument("--out", default=None)
    args = p.parse_args()
    rows, picks = [], {}
    for task in args.tasks:
        mine = []
        for n_wp in sorted(args.n_waypoints):
            r = measure(task, n_wp, Path(args.data_dir), args.n_windows, args.seed)
            mine.append(r)
            print(f"{task:<14} n_wp {n_wp:>3} (every {r['gap_steps']:5.1f} steps)  "
                  f"xi success {r['xi_success']:.3f}  key polyline in wall "
                  f"{r['key_polyline_in_wall']:.3f}  data {r['data_success']:.3f}", flush=True)
        picks[task] = pick(mine, args.tolerance)
        print(f"{task:<14} pick n_waypoints={picks[task]}", flush=True)
        rows += mine
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        with open(out / "key_density.csv", "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
        lines = ["| task | n_waypoints | every (steps) | ξ success, true keys | key polyline in "
                 "wall | data |", "|---|---|---|---|---|---|"]
        lines += [f"| {r['task']} | {r['n_waypoints']} | {r['gap_steps']:.1f} | "
                  f"{100 * r['xi_success']:.1f} | {100 * r['key_polyline_in_wall']:.1f} | "
                  f"{100 * r['data_success']:.1f} |" for r in rows]
        lines += ["", f"{args.n_windows} held-out (val) windows per row, seed {args.seed}; pick: "
                  "the fewest keys within " f"{100 * args.tolerance:.0f} points of the best: "
                  + ", ".join(f"{t} {n}" for t, n in picks.items()), ""]
        (out / "key_density.md").write_text("\n".join(lines))


if __name__ == "__main__":
    main()
