"""Two training jobs on one machine: each job's step time alone and side by side.

Run: ``hdiff-bench contention [--steps 300] [--method diffuser] [--legacy-steps 6]``.

Every job is a separate process that trains the ``cpu``-scale lower level on Maze2D umaze
through the real training loop (``hdiff.pipeline.train.train_module``: Lightning's fit with
the callbacks ``hdiff-train`` uses, fair share included), timing every optimiser step.
Measured, one after another in this run:

1. **alone**: one job with the default thread policy (fair share);
2. **alone, all cores**: one job with ``threads=<cores>``, the old default: the fair
   share must not make a lone job slower (target: within 10%);
3. **side by side**: two jobs with the default policy, the second started a few seconds
   after the first, so the first must narrow its pool while it runs;
4. **side by side, all cores each** (``--legacy-steps`` steps, 0 skips it; both jobs
   start their first step together): the old default, the collapse the fair share
   prevents.

Step times are medians over the steps both jobs of a pair ran at the same time.
It prints each case and the ratio to the lone job (fair share is 2x for two jobs).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from hdiff.pipeline import fair_share

STAGGER_S = 4.0


def worker(args) -> None:
    """One job: train ``args.steps`` steps and write every step's (start, end) times."""
    fair_share.apply(args.threads)
    import lightning as L
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    from hdiff.cli import CONF_DIR
    from hdiff.pipeline.config import lower_config
    from hdiff.pipeline.data import load_dataset
    from hdiff.pipeline.train import train_module
    from hdiff.planners.registry import planner_class
    from hdiff.planners.stats import dataset_stats
    from hdiff.tasks import get_task

    class StepTimes(L.Callback):
        def __init__(self):
            self.times: list[tuple[float, float, int]] = []

        def on_train_batch_start(self, *_a) -> None:
            self._t = time.time()

        def on_train_batch_end(self, *_a) -> None:
            import torch

            self.times.append((self._t, time.time(), torch.get_num_threads()))

    overrides = [f"method={args.method}", "experiment=cpu", f"data_dir={args.data_dir}",
                 f"task.datagen.n_steps={args.data_steps}", "progress_bar=false",
                 "progress_every_s=3600", f"experiment.steps={args.steps}",
                 "experiment.eval.every=0", "experiment.checkpoint_every=0",
                 f"threads={args.threads or 'null'}"]
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose("train", overrides=overrides)
    task = get_task(cfg.task)
    dataset = load_dataset(task, cfg)
    stats = dataset_stats(task, dataset, OmegaConf.to_container(cfg.method, resolve=True),
                          seed=0)
    stats["dataset_roughness"] = 0.0
    module = planner_class(cfg.method.kind)(lower_config(cfg, stats))
    timer = StepTimes()
    exp = OmegaConf.to_container(cfg.experiment, resolve=True)
    if args.barrier:   # start training together with the other jobs
        Path(args.barrier, f"ready-{os.getpid()}").touch()
        while len(list(Path(args.barrier).glob("ready-*"))) < args.n_jobs:
            time.sleep(0.05)
    train_module(module, cfg, "lower", dataset, exp, False, Path(args.out).parent, None,
                 extra_callbacks=(timer,))
    Path(args.out).write_text(json.dumps(timer.times))


def _spawn(args, out: Path, steps: int, threads: int | None, barrier: Path | None,
           n: int) -> subprocess.Popen:
    cmd = [sys.executable, __file__, "--worker", "--out", str(out), "--steps", str(steps),
           "--method", args.method, "--data-dir", str(args.data_dir),
           "--data-steps", str(args.data_steps), "--n-jobs", str(n)]
    if barrier is not None:
        cmd += ["--barrier", str(barrier)]
    if threads:
        cmd += ["--threads", str(threads)]
    return subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)


def _run(args, tmp: Path, name: str, steps: int, threads: int | None, n: int,
         together: bool = False) -> list[list[tuple[float, float, int]]]:
    """``n`` jobs, each started :data:`STAGGER_S` after the previous one, or (``together``)
    all starting their first step at once."""
    with fair_share.idle():   # this process only waits: the jobs are the ones timed
        return _run_jobs(args, tmp, name, steps, threads, n, together)


def _run_jobs(args, tmp: Path, name: str, steps: int, threads: int | None, n: int,
              together: bool) -> list[list[tuple[float, float, int]]]:
    barrier = tmp / f"{name}-barrier" if together else None
    if barrier is not None:
        barrier.mkdir()
    procs = []
    for k in range(n):
        procs.append((_spawn(args, tmp / f"{name}{k}.json", steps, threads, barrier, n), k))
        if k + 1 < n and not together:
            time.sleep(STAGGER_S)
    for proc, _ in procs:
        err = proc.communicate()[1]
        if proc.returncode != 0:
            sys.exit(f"a {name} job failed:\n{err[-3000:]}")
    return [json.loads((tmp / f"{name}{k}.json").read_text()) for _, k in procs]


def _median_ms(times, lo: float = -1.0, hi: float = float("inf"), skip: int = 5) -> float:
    inside = [e - s for s, e, _ in times[skip:] if s >= lo and e <= hi]
    if not inside:
        raise ValueError("the two jobs never trained at the same time; pass more --steps")
    return 1e3 * statistics.median(inside)


def _overlap(runs) -> tuple[float, float]:
    return (max(r[0][0] for r in runs), min(r[-1][1] for r in runs))


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--legacy-steps", type=int, default=6)
    parser.add_argument("--method", default="diffuser")
    parser.add_argument("--data-dir", type=Path, default=None,
                        help="a folder with (or for) a small umaze dataset")
    parser.add_argument("--data-steps", type=int, default=20000)
    parser.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--out", default=None, help=argparse.SUPPRESS)
    parser.add_argument("--threads", type=int, default=None, help=argparse.SUPPRESS)
    parser.add_argument("--barrier", default=None, help=argparse.SUPPRESS)
    parser.add_argument("--n-jobs", type=int, default=1, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    os.environ.setdefault("MLFLOW_DISABLE_TELEMETRY", "true")
    if args.worker:
        worker(args)
        return
    cores = fair_share.cores()
    with tempfile.TemporaryDirectory(prefix="hdiff-contention-") as tmp_dir:
        tmp = Path(tmp_dir)
        if args.data_dir is None:
            args.data_dir = tmp / "data"
        _prepare_data(args)
        print(f"{cores} cores; {args.method} at experiment=cpu on maze2d_umaze, "
              f"{args.steps} steps a job, other hdiff jobs now: {fair_share.live_jobs() - 1}",
              flush=True)
        alone = _median_ms(_run(args, tmp, "alone", args.steps, None, 1)[0])
        print(f"alone, fair share:                {alone:8.1f} ms/step", flush=True)
        full = _median_ms(_run(args, tmp, "full", args.steps, cores, 1)[0])
        print(f"alone, threads={cores} (old default):   {full:8.1f} ms/step   "
              f"fair/old {alone / full:.2f}x", flush=True)
        pair = _run(args, tmp, "pair", args.steps, None, 2)
        lo, hi = _overlap(pair)
        for k, times in enumerate(pair):
            ms = _median_ms(times, lo, hi)
            threads = sorted({t for s, e, t in times if s >= lo and e <= hi})
            print(f"side by side, fair share, job {k}:  {ms:8.1f} ms/step   "
                  f"{ms / alone:.2f}x alone   (torch threads while paired: {threads})",
                  flush=True)
        if args.legacy_steps > 0:
            legacy = _run(args, tmp, "legacy", args.legacy_steps + 1, cores, 2, together=True)
            lo, hi = _overlap(legacy)
            for k, times in enumerate(legacy):
                ms = _median_ms(times, lo, hi, skip=1)
                print(f"side by side, threads={cores} each, job {k}: {ms:8.1f} ms/step   "
                      f"{ms / alone:.1f}x alone", flush=True)


def _prepare_data(args) -> None:
    from hydra import compose, initialize_config_dir

    from hdiff.cli import CONF_DIR
    from hdiff.tasks import get_task

    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose("train", overrides=[f"data_dir={args.data_dir}",
                                          f"task.datagen.n_steps={args.data_steps}"])
    task = get_task(cfg.task)
    try:
        task.dataset(Path(args.data_dir))
    except FileNotFoundError:
        task.generate_dataset(Path(args.data_dir), 0, {"n_steps": args.data_steps,
                                                       "workers": 1})


if __name__ == "__main__":
    main()
