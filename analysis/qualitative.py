"""The paper's qualitative figures, redrawn from evaluation runs' artifacts.

* velocity consistency (paper Fig. 9): a plan's velocity channel v_t against the finite
  differences (p_{t+1} − p_t) / dt of its positions, per method (Maze2D);
* denoising process (Fig. 6): intermediate reverse-diffusion steps of the chain stored in
  ``rollouts.rrd`` (entity ``/denoising`` on the ``diffusion_step`` timeline; step 0 is the
  prior sample, the last step the plan), per method;
* sample trajectories (Figs. 7–8): the same evaluation tasks planned by every method, on the
  maze (Maze2D) or as end-effector paths among the blocks (KUKA).

Every figure is written as ``<stem>.png`` and ``<stem>.pdf``.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from analysis.figures import save_figure  # noqa: E402
from analysis.paper import method_label  # noqa: E402
from hdiff.tracking import DIFFUSION_TIMELINE, download_artifact  # noqa: E402

CHAIN_ENTITY = "/denoising"


def load_plans(tracking_uri: str, eval_run_id: str, cache_dir: Path) -> dict[str, np.ndarray]:
    """The ``plans.npz`` artifact of an evaluation run, as a dict of arrays."""
    path = download_artifact(eval_run_id, "plans.npz", Path(cache_dir) / eval_run_id,
                             tracking_uri)
    with np.load(path) as data:
        return {k: data[k] for k in data.files}


def read_chain(rrd_path: Path, entity: str = CHAIN_ENTITY) -> tuple[np.ndarray, np.ndarray]:
    """``(steps (S,), chain (S, B, H, d))`` of the line strips logged at ``entity`` on the
    ``diffusion_step`` timeline of a Rerun recording."""
    from rerun.chunk import RrdReader

    rrd_path = Path(rrd_path)
    if not rrd_path.is_file():
        raise FileNotFoundError(f"no recording at {rrd_path}; download the run's rollouts.rrd")
    frames: dict[int, np.ndarray] = {}
    for chunk in RrdReader(rrd_path).stream():
        if chunk.entity_path != entity or DIFFUSION_TIMELINE not in chunk.timeline_names:
            continue
        batch = chunk.to_record_batch()
        strips = next((n for n in batch.schema.names if n.endswith(":strips")), None)
        if strips is None:
            continue
        steps = batch.column(DIFFUSION_TIMELINE).to_pylist()
        for step, value in zip(steps, batch.column(strips).to_pylist(), strict=True):
            if step is not None and value is not None:
                frames[int(step)] = np.asarray(value, dtype=np.float64)
    if not frames:
        raise ValueError(f"{rrd_path} holds no line strips at {entity} on the "
                         f"{DIFFUSION_TIMELINE} timeline; evaluate with hdiff-eval, which "
                         "logs the denoising chain there")
    steps = sorted(frames)
    return np.array(steps), np.stack([frames[s] for s in steps])


def load_chain(tracking_uri: str, eval_run_id: str, cache_dir: Path
               ) -> tuple[np.ndarray, np.ndarray]:
    """:func:`read_chain` of an evaluation run's ``rollouts.rrd`` artifact."""
    path = download_artifact(eval_run_id, "rollouts.rrd", Path(cache_dir) / eval_run_id,
                             tracking_uri)
    return read_chain(path)


def velocity_figure(plans_by_method: Mapping[str, Mapping[str, np.ndarray]], path_stem: Path,
                    plan_index: int = 0, title: str | None = None) -> list[Path]:
    """Columns: methods; rows: v_x, v_y of plan ``plan_index``, generated (blue) against the
    finite differences of the generated positions (orange)."""
    if not plans_by_method:
        raise ValueError("no Maze2D plans to draw; pass at least one method's plans.npz")
    methods = list(plans_by_method)
    fig, axes = plt.subplots(2, len(methods), figsize=(4.2 * len(methods), 4.6),
                             squeeze=False, sharex=True)
    for col, method in enumerate(methods):
        plans = plans_by_method[method]
        b = min(plan_index, len(plans["positions"]) - 1)
        pos = np.asarray(plans["positions"][b], dtype=np.float64)
        vel = np.asarray(plans["velocities"][b], dtype=np.float64)
        fd = np.diff(pos, axis=0) / float(plans["dt"])
        mae = np.abs(vel[:-1] - fd).mean()
        t = np.arange(len(pos))
        for row, axis in enumerate("xy"):
            ax = axes[row, col]
            ax.plot(t, vel[:, row], color="tab:blue", lw=1.2, label="generated velocity")
            ax.plot(t[:-1], fd[:, row], color="tab:orange", lw=1.2,
                    label="finite difference of positions")
            ax.set_ylabel(f"v_{axis}")
            ax.grid(alpha=0.3)
        axes[0, col].set_title(f"{method_label(method)} (plan {b}, MAE {mae:.3g})")
        axes[1, col].set_xlabel("step")
    axes[0, 0].legend(fontsize=7)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return save_figure(fig, path_stem)


def maze_samples_figure(plans_by_method: Mapping[str, Mapping[str, np.ndarray]],
                        path_stem: Path, n_plans: int = 4, title: str | None = None
                        ) -> list[Path]:
    """Rows: methods; columns: the first ``n_plans`` evaluation tasks, each drawn by
    :func:`hdiff.tasks.maze2d.plotting.draw_plan` (start green, goal red star, upper-level
    waypoints orange x, path coloured by time); the panel title says whether it succeeded."""
    from hdiff.tasks.maze2d.metrics import maze_of
    from hdiff.tasks.maze2d.plotting import draw_plan

    if not plans_by_method:
        raise ValueError("no Maze2D plans to draw; pass at least one method's plans.npz")
    methods = list(plans_by_method)
    n = min([n_plans] + [len(p["positions"]) for p in plans_by_method.values()])
    fig, axes = plt.subplots(len(methods), n, figsize=(2.6 * n, 2.7 * len(methods)),
                             squeeze=False)
    for row, method in enumerate(methods):
        plans = plans_by_method[method]
        maze = maze_of(plans)
        for b in range(n):
            ax = axes[row, b]
            draw_plan(ax, maze, plans, b, marker_scale=0.8)
            verdict = ""
            if "success" in plans:
                verdict = " ok" if bool(plans["success"][b]) else " fail"
            ax.set_title(f"task {b}{verdict}", fontsize=8)
        axes[row, 0].set_ylabel(method_label(method))
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return save_figure(fig, path_stem)


def kuka_samples_figure(plans_by_method: Mapping[str, Mapping[str, np.ndarray]],
                        path_stem: Path, n_plans: int = 3, title: str | None = None
                        ) -> list[Path]:
    """Rows: the first ``n_plans`` evaluation tasks; columns: methods. Each panel shows the
    initial arm (grey), the end-effector path (cyan) and the blocks (grasp block o, release
    block s); the title says whether the plan succeeded."""
    from hdiff.tasks.kuka.kinematics import ee_position_np, link_origins_np
    from hdiff.tasks.kuka.viz import draw_scene

    if not plans_by_method:
        raise ValueError("no KUKA plans to draw; pass at least one method's plans.npz")
    methods = list(plans_by_method)
    n = min([n_plans] + [len(p["joints"]) for p in plans_by_method.values()])
    fig = plt.figure(figsize=(3.6 * len(methods), 3.3 * n))
    for row in range(n):
        for col, method in enumerate(methods):
            plans = plans_by_method[method]
            ax = fig.add_subplot(n, len(methods), row * len(methods) + col + 1, projection="3d")
            joints = np.asarray(plans["joints"][row], dtype=np.float64)
            verdict = ""
            if "success" in plans:
                verdict = " ok" if bool(plans["success"][row]) else " fail"
            draw_scene(ax, link_origins_np(joints[0]), ee_position_np(joints),
                       plans["blocks"][row], int(plans["grasp_block"][row]),
                       int(plans["release_block"][row]),
                       f"{method_label(method)}: task {row}{verdict}", labelsize=5)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return save_figure(fig, path_stem)


def chain_columns(n_frames: int, n_cols: int) -> list[int]:
    """``n_cols`` frame indices evenly spread from the prior sample to the plan."""
    return sorted({int(round(x)) for x in np.linspace(0, n_frames - 1, min(n_cols, n_frames))})


def denoising_figure(chains_by_method: Mapping[str, tuple[np.ndarray, np.ndarray]],
                     path_stem: Path, maze_name: str | None = None, n_cols: int = 5,
                     title: str | None = None) -> list[Path]:
    """Rows: methods; columns: reverse steps from the prior sample (left) to the plan
    (right), every stored plan of the chain as a line; on the maze for Maze2D (2-D
    chains), in 3-D end-effector space for KUKA."""
    if not chains_by_method:
        raise ValueError("no denoising chains to draw; pass at least one method's chain")
    methods = list(chains_by_method)
    fig = plt.figure(figsize=(2.7 * n_cols, 3.1 * len(methods)))
    maze = None
    if maze_name is not None:
        from hdiff.tasks.maze2d.layouts import Maze
        from hdiff.tasks.maze2d.plotting import draw_maze

        maze = Maze(maze_name)
    for row, method in enumerate(methods):
        steps, chain = chains_by_method[method]
        cols = chain_columns(len(chain), n_cols)
        for c, idx in enumerate(cols):
            three_d = chain.shape[-1] == 3
            ax = fig.add_subplot(len(methods), n_cols, row * n_cols + c + 1,
                                 projection="3d" if three_d else None)
            if maze is not None and not three_d:
                draw_maze(ax, maze)
            for strip in chain[idx]:
                ax.plot(*np.asarray(strip).T, lw=1.0)
            ax.set_title(f"{method_label(method)}: step {int(steps[idx])}/{int(steps[-1])}",
                         fontsize=7)
            if three_d:
                ax.tick_params(labelsize=5)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return save_figure(fig, path_stem)

