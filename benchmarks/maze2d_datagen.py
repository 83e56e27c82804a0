"""Time Maze2D dataset generation (target: 1M steps in <= 3 min on the 2-core machine).

    .venv/bin/python benchmarks/maze2d_datagen.py [--mazes umaze medium large]
        [--n-steps 1000000] [--workers N] [--data-dir DIR] [--figure PNG]

Without ``--data-dir`` the datasets go to a temporary folder that is deleted afterwards;
an existing dataset is verified and kept, so time only fresh folders.  ``--figure``
draws every maze's data (visited positions and a few episodes) into one PNG.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
import warnings
from pathlib import Path

from omegaconf import OmegaConf

from hdiff.cli import CONF_DIR
from hdiff.tasks import get_task
from hdiff.tasks.maze2d import storage


def load_task(maze: str, n_steps: int):
    cfg = OmegaConf.load(CONF_DIR / "task" / f"maze2d_{maze}.yaml")
    cfg.datagen.n_steps = n_steps
    return get_task(cfg)


def run(maze: str, n_steps: int, workers: int, data_dir: Path) -> None:
    task = load_task(maze, n_steps)
    existed = storage.dataset_dir(data_dir, storage.generated_id(maze, 0, n_steps)).exists()
    t0 = time.perf_counter()
    path = task.generate_dataset(data_dir, 0, {"n_steps": n_steps, "workers": workers})
    t1 = time.perf_counter()
    stats = task.statistics(data_dir)
    t2 = time.perf_counter()
    timing = ("existing dataset, verified (not a generation timing)" if existed else
              f"generate+write {t1 - t0:.1f} s ({n_steps / (t1 - t0):,.0f} steps/s)")
    print(f"{maze}: {n_steps} steps, {workers} workers: {timing}; "
          f"load+verify {t2 - t1:.1f} s; {path}")
    print(f"  episodes {stats['n_episodes']} (reached goal {stats['n_successful_episodes']}), "
          f"mean length {stats['mean_episode_length']:.1f}, "
          f"dataset AR {stats['dataset_roughness']:.5f}, "
          f"dataset velocity MAE {stats['dataset_velocity_mae']:.4f} units/s")


def figure(mazes: list[str], n_steps: int, data_dir: Path, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from hdiff.tasks.maze2d import draw_maze

    fig, axes = plt.subplots(1, len(mazes), figsize=(4.2 * len(mazes), 4.2), squeeze=False)
    for ax, maze in zip(axes[0], mazes, strict=True):
        task = load_task(maze, n_steps)
        episodes = task.episodes(data_dir)
        stats = task.statistics(data_dir)
        draw_maze(ax, task.maze)
        pos = np.concatenate([e.states[:, :2] for e in episodes])[:200_000]
        ax.scatter(pos[:, 0], pos[:, 1], s=0.05, alpha=0.15, color="tab:blue", rasterized=True)
        for e, c in zip(episodes[100:105], plt.cm.autumn(np.linspace(0, 0.8, 5)), strict=True):
            ax.plot(e.states[:, 0], e.states[:, 1], color=c, lw=1.2)
            ax.plot(*e.goal, "*", color=c, ms=9, mec="k", mew=0.4)
        ax.set_title(f"{maze}: {stats['n_episodes']} episodes, mean length "
                     f"{stats['mean_episode_length']:.0f}\nAR {stats['dataset_roughness']:.4f}",
                     fontsize=9)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)
    print(f"figure written to {path}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--mazes", nargs="+", default=["umaze"])
    ap.add_argument("--n-steps", type=int, default=1_000_000)
    ap.add_argument("--workers", type=int, default=os.cpu_count())
    ap.add_argument("--data-dir", type=Path, default=None)
    ap.add_argument("--figure", type=Path, default=None)
    args = ap.parse_args()
    warnings.simplefilter("ignore", UserWarning)
    with tempfile.TemporaryDirectory() as tmp:
        data_dir = args.data_dir or Path(tmp)
        for maze in args.mazes:
            run(maze, args.n_steps, args.workers, data_dir)
        if args.figure is not None:
            figure(args.mazes, args.n_steps, data_dir, args.figure)


if __name__ == "__main__":
    main()
