"""The upper level alone, on held-out windows, as it trains: pick its settings by
measurement before any lower level trains.

Trains the task's upper level (``experiment.upper`` of the composed config, any override
accepted, e.g. ``experiment.upper.prediction=x0``) with Adam and its EMA, and at each of
``--evals`` steps samples the EMA model on ``--n-windows`` held-out (``val``) windows,
``--samples`` key sets each (:func:`hdiff.pipeline.upper_report.assess_upper`): the
waypoint-in-wall and segment-in-wall rates, and the position error against the straight
line's.  One line per evaluation, and with ``--out`` a CSV rewritten after each one (a run
stopped with Ctrl-C keeps the points it has).  ``threads=N`` among the overrides sets torch's
threads, as for ``hdiff-train``.

Run: ``hdiff-bench upper_level --task maze2d_medium --steps 20000 --evals 2500 5000 10000
20000 --data-dir data -- experiment.upper.prediction=x0 experiment.upper.lr=1e-3``.

``--model runs/<upper run id>/planner.pt`` measures a trained upper level instead (its own
task and config; no training): one line, and the CSV with ``--out``.  With ``--samples`` ≥ 2
the line includes ``spread_auc``, whether the samples' spread flags the waypoints that lie in
a wall (:func:`hdiff.tasks.maze2d.metrics.spread_detection`).
"""

from __future__ import annotations

import argparse
import csv
import time
from pathlib import Path

import torch
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from hdiff.pipeline import fair_share
from hdiff.pipeline.config import upper_config, validate
from hdiff.pipeline.upper_report import assess_upper
from hdiff.planners import checkpoints
from hdiff.planners.stats import dataset_stats
from hdiff.planners.upper import UpperPlanner
from hdiff.tasks import get_task

CONF = Path(__file__).resolve().parents[1] / "conf"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--task", default="maze2d_medium")
    p.add_argument("--steps", type=int, default=20000)
    p.add_argument("--evals", type=int, nargs="+", default=[2500, 5000, 10000, 20000])
    p.add_argument("--n-windows", type=int, default=500)
    p.add_argument("--samples", type=int, default=2)
    p.add_argument("--experiment", default="cpu", help="the scale: smoke | cpu | paper")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--data-dir", default="data")
    p.add_argument("--out", type=Path, default=None, help="write upper_level.csv here")
    p.add_argument("--model", type=Path, default=None,
                   help="measure this trained upper level's model file, no training")
    p.add_argument("overrides", nargs="*", help="config overrides (after --)")
    args = p.parse_args()
    with initialize_config_dir(config_dir=str(CONF), version_base=None):
        cfg = compose("train", overrides=[f"task={args.task}", "method=hgpmp",
                                          f"experiment={args.experiment}",
                                          f"data_dir={args.data_dir}", f"seed={args.seed}",
                                          *args.overrides])
    validate(cfg)
    if cfg.get("threads"):   # threads=N, as for hdiff-train (else hdiff-bench's fair share)
        fair_share.resize(int(cfg.threads))
    if args.model is not None:
        measure_trained(args)
        return
    task = get_task(cfg.task)
    data = task.dataset(Path(args.data_dir), "train")
    stats = dataset_stats(task, data, OmegaConf.to_container(cfg.method, resolve=True),
                          seed=args.seed)
    torch.manual_seed(args.seed)
    upper = UpperPlanner(upper_config(cfg, stats))
    opt = torch.optim.Adam(upper.denoiser.parameters(), lr=upper.config["optim"]["lr"])
    loader = torch.utils.data.DataLoader(data, batch_size=int(cfg.experiment.upper.batch_size),
                                         shuffle=True, drop_last=True)
    evals, rows, step, t0 = set(args.evals), [], 0, time.perf_counter()
    print(f"{args.task}: upper level {OmegaConf.to_container(cfg.experiment.upper)}", flush=True)
    while step < args.steps:
        for batch in loader:
            loss = upper.loss(batch)
            opt.zero_grad()
            loss.backward()
            opt.step()
            step += 1
            upper.ema.update(upper.denoiser, step)
            if step in evals:
                metrics, _ = assess_upper(upper.eval(), Path(args.data_dir), args.n_windows,
                                          args.samples, args.seed)
                upper.train()
                row = {"step": step, "loss": loss.item(), "seconds": time.perf_counter() - t0,
                       **{k: v for k, v in metrics.items() if not k[-1].isdigit()}}
                rows.append(row)
                print("  ".join(f"{k} {v:.4g}" for k, v in row.items()), flush=True)
                if args.out:   # after every evaluation: a stopped run keeps its points
                    write_rows(args.out / "upper_level.csv", rows)
            if step >= args.steps:
                break


def measure_trained(args: argparse.Namespace) -> None:
    """One held-out measurement of the upper level stored at ``args.model``."""
    upper = checkpoints.load(args.model)
    if not isinstance(upper, UpperPlanner):
        raise ValueError(f"{args.model} is not an upper level's model file; pass the "
                         "planner.pt of a run tagged hdiff.role=upper.")
    t0 = time.perf_counter()
    metrics, _ = assess_upper(upper, Path(args.data_dir), args.n_windows, args.samples,
                              args.seed)
    row = {"model": str(args.model), "seconds": time.perf_counter() - t0,
           **{k: v for k, v in metrics.items() if not k[-1].isdigit()}}
    print("  ".join(f"{k} {v:.4g}" if isinstance(v, float) else f"{k} {v}"
                    for k, v in row.items()), flush=True)
    if args.out:
        write_rows(args.out / "upper_level.csv", [row])


def write_rows(path: Path, rows: list[dict]) -> None:
    """Write ``rows`` as a CSV, through a temporary file so a reader never sees half of it."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".csv.tmp")
    with tmp.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    tmp.replace(path)


if __name__ == "__main__":
    main()
