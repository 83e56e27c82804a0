"""Throughput of KUKA demo generation: valid demos per second (target ≥ 5 on 2 cores).

    .venv/bin/python benchmarks/kuka_datagen.py [--n 200] [--workers 1 2] [--seed 0]
    .venv/bin/python benchmarks/kuka_datagen.py --workers --oracle [--figure PATH] [--rrd PATH]

Each run generates ``n`` valid demos (scripting, IK, pybullet replay and validation,
no disk I/O) and prints wall time, valid demos/s, attempts/s and the acceptance rate.
``--oracle`` times ``eval_conditions`` and scores the demo script itself (zero slack) on the
evaluation tasks, including the executed replay; ``--figure`` saves its snapshot sheet.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
from omegaconf import OmegaConf

from hdiff.tasks import get_task
from hdiff.tasks.kuka import KukaTask, score
from hdiff.tasks.kuka.datagen import generate
from hdiff.tasks.kuka.demos import script_motion
from hdiff.tasks.kuka.scene import Scene

CONF = Path(__file__).resolve().parents[1] / "conf" / "task" / "kuka_stack.yaml"


def throughput(task: KukaTask, n: int, seed: int, workers: list[int]) -> None:
    base = None
    for w in workers:
        t0 = time.perf_counter()
        _, stats = generate(task.demo_cfg, n, seed, workers=w, progress=False)
        wall = time.perf_counter() - t0
        rate = n / wall
        base = base or rate
        print(f"workers={w}: {n} valid demos in {wall:.1f} s -> {rate:.2f} valid demos/s "
              f"({stats['n_attempts'] / wall:.2f} attempts/s, acceptance "
              f"{stats['acceptance']:.3f}, rejections {stats['reasons']}); "
              f"x{rate / base:.2f} vs workers={workers[0]}")


def oracle(task: KukaTask, figure: Path | None, rrd: Path | None = None) -> None:
    t0 = time.perf_counter()
    cond = task.eval_conditions()
    print(f"eval_conditions({len(cond['q0'])}): {time.perf_counter() - t0:.2f} s")
    fast = replace(task.demo_cfg, slack=(0, 0), short_segment=(task.demo_cfg.short_segment[0],) * 2)
    scene = Scene()
    joints, flags = [], []
    for i in range(len(cond["q0"])):
        s, reason = script_motion(scene, np.random.default_rng([0, i]), fast,
                                  cond["blocks"][i].astype(np.float64),
                                  cond["q0"][i].astype(np.float64), int(cond["grasp_block"][i]),
                                  int(cond["release_block"][i]))
        if s is None:
            raise ValueError(f"the script cannot solve evaluation task {i} ({reason})")
        joints.append(s.joints)
        flags.append(s.flags)
    scene.close()
    plans = task.make_plans(np.array(joints), cond, {"upper": np.array(flags)})
    t0 = time.perf_counter()
    metrics = score(plans, executed=True)
    print(f"scripted oracle: {metrics} (scored with replay in {time.perf_counter() - t0:.1f} s)")
    if figure is not None:
        pick = [0, 1, 3]
        sel = {k: v[pick] if isinstance(v, np.ndarray) and v.ndim and len(v) == len(joints)
               else v for k, v in plans.items()}
        print(f"figure: {task.plot_plans(sel, figure, max_plans=len(pick))}")
    if rrd is not None:  # the scripted plans stacking, for hdiff-replay
        from hdiff.tracking import open_recording

        first = {k: v[:4] if isinstance(v, np.ndarray) and v.ndim and len(v) == len(joints)
                 else v for k, v in plans.items()}
        with open_recording("hdiff-kuka-scripted", rrd) as rec:
            task.log_rerun(first, rec)
        print(f"recording: {rrd}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=200, help="valid demos per run")
    parser.add_argument("--workers", type=int, nargs="*", default=[1, 2])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--oracle", action="store_true")
    parser.add_argument("--figure", type=Path, default=None)
    parser.add_argument("--rrd", type=Path, default=None,
                        help="with --oracle: write a Rerun recording of 4 scripted plans")
    args = parser.parse_args()
    task = get_task(OmegaConf.load(CONF))
    if args.workers:
        throughput(task, args.n, args.seed, args.workers)
    if args.oracle:
        oracle(task, args.figure, args.rrd)


if __name__ == "__main__":
    main()
