"""Planner speed, measured side by side in one process: training step, planning latency,
and the cost of the evaluation callback and of logging.

Run: ``hdiff-bench planners [--task maze2d_umaze] [--scale cpu] [--data-dir data]``.
A missing dataset is generated at smoke size into a temporary folder.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from hdiff.cli import CONF_DIR
from hdiff.pipeline.config import lower_config, upper_config
from hdiff.pipeline.evaluate import metrics_of, plan_tasks
from hdiff.planners import UpperPlanner, planner_class
from hdiff.planners.checkpoints import attach_upper
from hdiff.planners.stats import dataset_stats, sample_items
from hdiff.tasks import get_task

METHODS = ["diffuser", "diffuser_keycond", "edmp", "hgpmp"]


def median(fn, repeats: int) -> float:
    fn()
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return float(np.median(out))


def compose_cfg(task: str, scale: str, method: str, data_dir: Path):
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return compose("train", overrides=[f"task={task}", f"method={method}",
                                           f"experiment={scale}", f"data_dir={data_dir}"])


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="maze2d_umaze")
    parser.add_argument("--scale", default="cpu")
    parser.add_argument("--data-dir", type=Path, default=Path("data"))
    parser.add_argument("--repeats", type=int, default=20)
    args = parser.parse_args(argv)
    os.environ.setdefault("MLFLOW_DISABLE_TELEMETRY", "true")
    base = compose_cfg(args.task, args.scale, "hgpmp", args.data_dir)
    task = get_task(base.task)
    try:
        data = task.dataset(args.data_dir)
    except FileNotFoundError:
        tmp = Path(tempfile.mkdtemp())
        task.generate_dataset(tmp, 0, OmegaConf.to_container(base.task.smoke_datagen))
        args.data_dir, data = tmp, task.dataset(tmp)
    stats = dataset_stats(task, data, OmegaConf.to_container(base.method), n=2048)
    stats["dataset_roughness"] = 0.0
    batch_size = int(base.experiment.batch_size)
    batch = {k: torch.as_tensor(v) for k, v in sample_items(data, batch_size, 1).items()}
    upper = UpperPlanner(upper_config(base, stats)).eval()
    print(f"task {args.task}, scale {args.scale}, batch {batch_size}, "
          f"UNet {OmegaConf.to_container(base.experiment.unet)}, torch threads "
          f"{torch.get_num_threads()}")
    print(f"{'method':<18} {'train step':>11} {'vs diffuser':>11} {'plan b=1':>10} "
          f"{'plan b=100':>11}")
    modules, steppers = {}, {}
    for method in METHODS:
        cfg = compose_cfg(args.task, args.scale, method, args.data_dir)
        module = planner_class(method)(lower_config(cfg, stats))
        module.log = lambda *a, **k: None
        opt = module.configure_optimizers()
        if module.needs_upper:
            attach_upper(module, upper)

        def step(module=module, opt=opt):
            opt.zero_grad()
            module.training_step(batch, 0).backward()
            opt.step()

        step()  # warm-up
        modules[method], steppers[method] = module, step
    times: dict[str, list[float]] = {m: [] for m in METHODS}
    for _ in range(args.repeats):  # round-robin, so load changes hit every method alike
        for method in METHODS:
            t0 = time.perf_counter()
            steppers[method]()
            times[method].append(time.perf_counter() - t0)
    steps = {m: float(np.median(t)) for m, t in times.items()}
    for method, module in modules.items():
        module.eval()
        lat = {}
        for n in (1, 100):
            cond = task.eval_conditions(n, 0)
            lat[n] = median(lambda cond=cond, module=module: plan_tasks(module, cond), 2) / n
        print(f"{method:<18} {steps[method]*1e3:9.1f}ms {steps[method]/steps['diffuser']:10.2f}x "
              f"{lat[1]*1e3:8.0f}ms {lat[100]*1e3:9.1f}ms")
    last = modules["hgpmp"]
    every, n_eval = int(base.experiment.eval.every), int(base.experiment.eval.n_tasks)
    cond = task.eval_conditions(n_eval, 0)
    t_eval = median(lambda: metrics_of(last, plan_tasks(last, cond)), 2)
    frac = t_eval / (every * steps["hgpmp"])
    print(f"\nevaluation callback ({n_eval} tasks every {every} steps): {t_eval:.2f} s per call "
          f"= {100 * frac:.1f}% of training time")
    print_logging_overhead(steps["hgpmp"], int(base.experiment.log_every))


def print_logging_overhead(step_s: float, every: int) -> None:
    """One MLflow metric batch to a fresh sqlite store, amortised over ``every`` steps."""
    from hdiff.tracking import client, get_or_create_experiment, log_metrics

    tmp = Path(tempfile.mkdtemp())
    uri = f"sqlite:///{tmp / 'mlflow.db'}"
    exp = get_or_create_experiment("bench", uri)
    mlc = client(uri)
    run = mlc.create_run(exp).info.run_id
    counter = iter(range(10**6))
    t = median(lambda: log_metrics(mlc, run, {"train/loss": 1.0}, step=next(counter)), 20)
    print(f"logging one metric batch: {t*1e3:.1f} ms every {every} steps = "
          f"{100 * t / (every * step_s):.2f}% of training time")


if __name__ == "__main__":
    main()
