"""The paper's qualitative figures, redrawn from evaluation runs' artifacts.

* velocity consistency (paper Fig. 9): a plan's velocity channel v_t against the finite
  differences (p_{t+1} − p_t) / dt of its positions, per method (Maze2D);
* denoising process (Fig. 6): intermediate reverse-diffusion steps of the chain stored in
  ``rollouts.rrd`` (entity ``/denoising`` on the ``diffusion_step`` timeline; step 0 is the
  prior sample, the last step the plan), per method, one colour per task, with the tasks'
  starts and goals when their plans are given;
* sample trajectories (Figs. 7–8): the same evaluation tasks planned by every method, on the
  maze (Maze2D) or as end-effector paths among the blocks (KUKA), with starts and goals.

Every figure has a legend of what it draws and is written as ``<stem>.png`` and
``<stem>.pdf``.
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
    waypoints orange x, path coloured by time, a failure's first wall crossing or missed
    end in red); the panel title says whether it succeeded; one legend names what was
    drawn."""
    from hdiff.tasks.maze2d.metrics import maze_of
    from hdiff.tasks.maze2d.plotting import draw_plan, plan_legend_entries

    if not plans_by_method:
        raise ValueError("no Maze2D plans to draw; pass at least one method's plans.npz")
    methods = list(plans_by_method)
    n = min([n_plans] + [len(p["positions"]) for p in plans_by_method.values()])
    fig, axes = plt.subplots(len(methods), n, figsize=(2.6 * n, 2.7 * len(methods) + 0.6),
                             squeeze=False, layout="constrained")
    drawn, shown = [], []
    for row, method in enumerate(methods):
        plans = plans_by_method[method]
        maze = maze_of(plans)
        for b in range(n):
            ax = axes[row, b]
            drawn.append(draw_plan(ax, maze, plans, b, marker_scale=0.8))
            shown.append((plans, b))
            verdict = ""
            if "success" in plans:
                verdict = " ok" if bool(plans["success"][b]) else " fail"
            ax.set_title(f"task {b}{verdict}", fontsize=8)
        axes[row, 0].set_ylabel(method_label(method))
    handles, labels = plan_legend_entries(drawn, shown)
    fig.legend(handles, labels, loc="outside lower center", ncol=min(len(handles), 4),
               fontsize=7, frameon=False)
    if title:
        fig.suptitle(title)
    return save_figure(fig, path_stem)


def kuka_start_goal(plans: Mapping[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """(B, 3) tool positions at each plan's first state (the start) and (B, 3) place
    points (the goal: the grasp block's target on the release block)."""
    from hdiff.tasks.kuka.kinematics import ee_position_np

    joints = np.asarray(plans["joints"], dtype=np.float64)
    return ee_position_np(joints[:, 0]), np.asarray(plans["place_point"], dtype=np.float64)


def kuka_legend(n_blocks: int) -> tuple[list, list[str]]:
    """Legend (handles, labels) of a KUKA panel: the styles of
    :func:`hdiff.tasks.kuka.viz.draw_scene` and of the markers added here."""
    line = plt.Line2D
    entries = [(line([], [], ls="-", marker="o", color="0.3", lw=2.5, ms=3), "arm at t=0"),
               (line([], [], color="tab:cyan", lw=1.2), "tool path"),
               (line([], [], ls="", marker="o", color="tab:green", mec="k"),
                "start (tool at t=0)"),
               (line([], [], ls="", marker="P", color="tab:purple", mec="k"), "grasp point"),
               (line([], [], ls="", marker="*", ms=10, color="tab:red", mec="k"),
                "goal: place point"),
               (line([], [], ls="", marker="o", color="0.5"), "grasp block"),
               (line([], [], ls="", marker="s", color="0.5"), "release block")]
    if n_blocks > 2:
        entries.append((line([], [], ls="", marker="^", color="0.5"), "other blocks"))
    return [h for h, _ in entries], [label for _, label in entries]


def kuka_samples_figure(plans_by_method: Mapping[str, Mapping[str, np.ndarray]],
                        path_stem: Path, n_plans: int = 3, title: str | None = None
                        ) -> list[Path]:
    """Rows: the first ``n_plans`` evaluation tasks; columns: methods. Each panel shows the
    initial arm (grey), the end-effector path (cyan), its start (green o), the grasp point
    (purple +), the place point (the goal, red star) and the blocks (grasp block o,
    release block s, coloured per block); the title says whether the plan succeeded; one
    legend names them."""
    from hdiff.tasks.kuka.kinematics import ee_position_np, link_origins_np
    from hdiff.tasks.kuka.viz import draw_scene

    if not plans_by_method:
        raise ValueError("no KUKA plans to draw; pass at least one method's plans.npz")
    methods = list(plans_by_method)
    n = min([n_plans] + [len(p["joints"]) for p in plans_by_method.values()])
    fig = plt.figure(figsize=(3.6 * len(methods), 3.3 * n + 0.7))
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
            start, goal = (x[row] for x in kuka_start_goal(plans))
            ax.scatter(*start, marker="o", color="tab:green", edgecolor="k", s=40,
                       depthshade=False)
            ax.scatter(*plans["grasp_point"][row], marker="P", color="tab:purple",
                       edgecolor="k", s=50, depthshade=False)
            ax.scatter(*goal, marker="*", color="tab:red", edgecolor="k", s=90,
                       depthshade=False)
    n_blocks = max(np.shape(p["blocks"])[1] for p in plans_by_method.values())
    handles, labels = kuka_legend(n_blocks)
    fig.legend(handles, labels, loc="lower center", ncol=4, fontsize=7, frameon=False)
    if title:
        fig.suptitle(title)
    fig.tight_layout(rect=(0, 0.7 / fig.get_figheight(), 1, 1))
    return save_figure(fig, path_stem)


def chain_columns(n_frames: int, n_cols: int) -> list[int]:
    """``n_cols`` frame indices evenly spread from the prior sample to the plan."""
    return sorted({int(round(x)) for x in np.linspace(0, n_frames - 1, min(n_cols, n_frames))})


def chain_start_goal(plans: Mapping[str, np.ndarray], n: int
                     ) -> tuple[np.ndarray, np.ndarray]:
    """(n, d) starts and goals of the first ``n`` tasks of a plans dict, in the space of
    its chain: Maze2D positions, or KUKA tool positions (:func:`kuka_start_goal`)."""
    if "maze" in plans:
        return (np.asarray(plans["starts"])[:n, :2], np.asarray(plans["goals"])[:n, :2])
    start, goal = kuka_start_goal(plans)
    return start[:n], goal[:n]


def step_title(step: int, last: int) -> str:
    """'s/S reverse steps', naming the prior sample (s = 0) and the plan (s = S)."""
    name = {0: " (prior sample)", last: " (plan)"}.get(step, "")
    return f"{step}/{last} reverse steps{name}"


def denoising_figure(chains_by_method: Mapping[str, tuple[np.ndarray, np.ndarray]],
                     path_stem: Path, maze_name: str | None = None, n_cols: int = 5,
                     title: str | None = None,
                     plans_by_method: Mapping[str, Mapping[str, np.ndarray]] | None = None
                     ) -> list[Path]:
    """Rows: methods; columns: reverse steps from the prior sample (left) to the plan
    (right), each panel titled with its step; every stored plan of the chain as a line of
    its own colour (the same task in every panel); on the maze for Maze2D (2-D chains),
    in 3-D end-effector space for KUKA.  A method with plans in ``plans_by_method`` (the
    evaluation's ``plans.npz``: the chain holds its first tasks) also gets each task's
    start (o) and goal (*) in its task's colour.  One legend names tasks and markers."""
    if not chains_by_method:
        raise ValueError("no denoising chains to draw; pass at least one method's chain")
    methods = list(chains_by_method)
    fig = plt.figure(figsize=(2.7 * n_cols, 3.1 * len(methods) + 0.6), layout="constrained")
    maze = None
    if maze_name is not None:
        from hdiff.tasks.maze2d.layouts import Maze
        from hdiff.tasks.maze2d.plotting import draw_maze

        maze = Maze(maze_name)
    handles: dict[str, object] = {}
    for row, method in enumerate(methods):
        steps, chain = chains_by_method[method]
        plans = (plans_by_method or {}).get(method)
        ends = None if plans is None else chain_start_goal(plans, chain.shape[1])
        for c, idx in enumerate(chain_columns(len(chain), n_cols)):
            three_d = chain.shape[-1] == 3
            ax = fig.add_subplot(len(methods), n_cols, row * n_cols + c + 1,
                                 projection="3d" if three_d else None)
            if maze is not None and not three_d:
                handles.setdefault("wall", draw_maze(ax, maze))
            handles |= _draw_chain_frame(ax, chain[idx], ends)
            ax.set_title(f"{method_label(method)}: "
                         f"{step_title(int(steps[idx]), int(steps[-1]))}", fontsize=7)
            if three_d:
                ax.tick_params(labelsize=5)
    fig.legend(list(handles.values()), list(handles), loc="outside lower center",
               ncol=min(len(handles), 6), fontsize=7, frameon=False)
    if title:
        fig.suptitle(title)
    return save_figure(fig, path_stem)


def _draw_chain_frame(ax, frame: np.ndarray, ends: tuple[np.ndarray, np.ndarray] | None
                      ) -> dict[str, object]:
    """One chain frame (B, H, d): task b's line in colour C<b>, with its start and goal
    from ``ends`` when given; returns {legend label: artist}."""
    drawn: dict[str, object] = {}
    for b, strip in enumerate(frame):
        color = f"C{b % 10}"
        drawn[f"task {b}"] = ax.plot(*np.asarray(strip).T, lw=1.0, color=color)[0]
        if ends is not None and b < len(ends[0]):
            ax.plot(*np.asarray(ends[0][b])[:, None], "o", color=color, mec="k", ms=5)
            ax.plot(*np.asarray(ends[1][b])[:, None], "*", color=color, mec="k", ms=9)
    if ends is not None:
        drawn["start (o, task colour)"] = plt.Line2D([], [], ls="", marker="o", color="0.6",
                                                     mec="k", ms=5)
        drawn["goal (*, task colour)"] = plt.Line2D([], [], ls="", marker="*", color="0.6",
                                                    mec="k", ms=9)
    return drawn
