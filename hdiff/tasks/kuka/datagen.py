"""Parallel, deterministic generation of the KUKA demonstration set.

Attempt k draws everything from ``numpy.random.default_rng([seed, k])`` in a freshly
restored pybullet world, and the demos of the first valid attempts in index order are kept
until there are ``n_demos``, so the result depends on ``seed`` only (not on the number of
workers).  An attempt is a function ``(scene, rng, cfg) -> (list of demos | None,
reason)``: one demo for ``kuka_stack`` (:func:`demos.single_demo`), one per stage for
the tower task (:func:`hdiff.tasks.kuka_tower.demos.tower_episode`).
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable, Iterator
from contextlib import closing
from dataclasses import asdict
from pathlib import Path

import numpy as np
from tqdm import tqdm

from hdiff.tasks.kuka import storage
from hdiff.tasks.kuka.demos import DemoConfig, single_demo
from hdiff.tasks.kuka.scene import Scene
from hdiff.tasks.workers import WorkerPool, n_workers

Attempt = Callable[[Scene, np.random.Generator, DemoConfig], tuple[list[dict] | None, str]]
_SCENE: Scene | None = None
_CFG: DemoConfig | None = None
_ATTEMPT: Attempt | None = None


def _init_worker(cfg: DemoConfig, attempt: Attempt) -> None:
    global _SCENE, _CFG, _ATTEMPT
    _CFG, _ATTEMPT = cfg, attempt
    _SCENE = Scene(cfg.dt, cfg.substeps, cfg.settle_steps)


def _attempt(job: tuple[int, int]) -> tuple[int, list[dict] | None, str]:
    seed, k = job
    demos, reason = _ATTEMPT(_SCENE, np.random.default_rng([seed, k]), _CFG)
    return k, demos, reason


def _attempts(cfg: DemoConfig, seed: int, workers: int, batch: int, attempt: Attempt
              ) -> Iterator[tuple[int, list[dict] | None, str]]:
    """Attempt results in index order, computed ``batch`` attempts at a time."""
    if workers <= 1:
        _init_worker(cfg, attempt)
        k = 0
        while True:
            yield _attempt((seed, k))
            k += 1
    with WorkerPool(workers, _init_worker, (cfg, attempt)) as pool:
        start = 0
        while True:
            jobs = [(seed, k) for k in range(start, start + batch)]
            yield from pool.imap(_attempt, jobs, chunksize=max(1, batch // (4 * workers)))
            start += batch


def generate(cfg: DemoConfig, n_demos: int, seed: int, workers: int | None = None,
             progress: bool = True, max_attempt_factor: int = 20,
             attempt: Attempt = single_demo, config_file: str = "conf/task/kuka_stack.yaml"
             ) -> tuple[dict[str, np.ndarray], dict]:
    """The demos of the first valid attempts, ``n_demos`` of them (stacked arrays, see
    :mod:`storage`), and stats."""
    if n_demos < 1:
        raise ValueError(f"n_demos={n_demos}; ask for at least one demo (n_demos=2000)")
    workers = n_workers(workers)
    batch = int(min(256, max(8 * workers, 1.5 * n_demos)))
    demos: list[dict] = []
    attempts: list[int] = []
    reasons: Counter[str] = Counter()
    with tqdm(total=n_demos, desc="kuka demos", unit="demo", disable=not progress) as bar, \
            closing(_attempts(cfg, seed, workers, batch, attempt)) as results:
        for k, found, reason in results:
            reasons[reason] += 1
            if found is not None:
                found = found[:n_demos - len(demos)]
                demos.extend(found)
                attempts.extend([k] * len(found))
                bar.update(len(found))
            if len(demos) == n_demos:
                break
            if k + 1 >= max_attempt_factor * n_demos:
                raise ValueError(f"only {len(demos)} valid demos in {k + 1} attempts "
                                 f"({dict(reasons)}); loosen the datagen settings in "
                                 f"{config_file}")
    arrays = {key: np.stack([d[key] for d in demos]) for key in demos[0]}
    arrays["attempt"] = np.array(attempts, dtype=np.int64)
    for key in ("joints", "block_poses", "final_poses"):
        arrays[key] = arrays[key].astype(np.float32)
    arrays["flags"] = arrays["flags"].astype(np.uint8)
    n_att = sum(reasons.values())
    stats = {"n_demos": n_demos, "n_attempts": n_att,
             "acceptance": reasons["ok"] / n_att,
             "reasons": dict(reasons), "generator": asdict(cfg), "seed": seed}
    return arrays, stats


def generate_to(path: Path, name: str, cfg: DemoConfig, n_demos: int, seed: int,
                workers: int | None = None, progress: bool = True,
                attempt: Attempt = single_demo) -> Path:
    """Generate and write the dataset folder ``path``; returns it."""
    arrays, stats = generate(cfg, n_demos, seed, workers, progress, attempt=attempt,
                             config_file=f"conf/task/{name}.yaml")
    return storage.write(path, arrays, {"task": name, **stats})
