"""Pictures of Maze2D plans: matplotlib PNGs and Rerun recordings."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Ellipse, Rectangle  # noqa: E402

from hdiff.tasks.maze2d.layouts import Maze  # noqa: E402
from hdiff.tasks.maze2d.metrics import maze_of  # noqa: E402


def draw_maze(ax: Any, maze: Maze) -> None:
    """Draw the wall squares of ``maze`` on a matplotlib axis (world coordinates)."""
    for x, y in maze.wall_centers:
        ax.add_patch(Rectangle((x - 0.5, y - 0.5), 1.0, 1.0, color="0.35", lw=0,
                               antialiased=False))
    x0, x1, y0, y1 = maze.extent
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])


def _cov_ellipse(mean: np.ndarray, cov: np.ndarray, color: Any) -> Ellipse:
    """The 2-sigma ellipse of a 2x2 covariance (or a (2,) diagonal)."""
    cov = np.diag(cov) if np.ndim(cov) == 1 else np.asarray(cov)
    vals, vecs = np.linalg.eigh(cov)
    angle = np.degrees(np.arctan2(vecs[1, -1], vecs[0, -1]))
    w, h = 4.0 * np.sqrt(np.maximum(vals[::-1], 0.0))
    return Ellipse(mean, w, h, angle=angle, fill=False, color=color, lw=0.8)


def draw_plan(ax: Any, maze: Maze, plans: dict[str, np.ndarray], b: int,
              marker_scale: float = 1.0) -> None:
    """Plan ``b`` on the maze: path (coloured by time), start (o), goal (*), waypoints (x)
    with 2-sigma ellipses from ``waypoint_cov`` ((B, n_wp, 2[, 2])) if given; a red end
    marker flags a plan whose ``success`` is False."""
    draw_maze(ax, maze)
    pos = np.asarray(plans["positions"][b])
    ax.scatter(pos[:, 0], pos[:, 1], c=np.linspace(0, 1, len(pos)), cmap="viridis",
               s=3 * marker_scale)
    ax.plot(*plans["starts"][b][:2], "o", color="tab:green", ms=7 * marker_scale)
    ax.plot(*plans["goals"][b][:2], "*", color="tab:red", ms=11 * marker_scale)
    if "waypoints" in plans:
        wp = np.asarray(plans["waypoints"][b])
        ax.plot(wp[:, 0], wp[:, 1], "x", color="tab:orange", ms=6 * marker_scale)
        if "waypoint_cov" in plans:
            for k in range(len(wp)):
                ax.add_patch(_cov_ellipse(wp[k, :2], plans["waypoint_cov"][b][k],
                                          "tab:orange"))
    if "success" in plans and not bool(plans["success"][b]):
        ax.plot(*pos[-1], "s", color="red", ms=5 * marker_scale)


def plans_figure(plans: dict[str, np.ndarray], max_plans: int = 8, title: str | None = None):
    """Figure of up to ``max_plans`` plans, each drawn by :func:`draw_plan` and titled
    success or failure, with one legend; the default title counts the successes."""
    maze = maze_of(plans)
    n = min(max_plans, len(plans["positions"]))
    cols = min(n, 4)
    rows = int(np.ceil(n / cols))
    scale = 2.5 + 0.2 * max(maze.n_cols, maze.n_rows)
    fig, axes = plt.subplots(rows, cols, figsize=(scale * cols, scale * rows + 0.8),
                             squeeze=False)
    for b, ax in enumerate(axes.ravel()):
        if b >= n:
            ax.axis("off")
            continue
        draw_plan(ax, maze, plans, b)
        ax.set_xlabel("x")
        ax.set_ylabel("y")
        if "success" in plans:
            ok = bool(plans["success"][b])
            ax.set_title(f"plan {b}: {'success' if ok else 'failure'}", fontsize=9,
                         color="tab:green" if ok else "tab:red")
    handles = [plt.Line2D([], [], ls="", marker="o", color="tab:green", label="start"),
               plt.Line2D([], [], ls="", marker="*", ms=10, color="tab:red", label="goal"),
               plt.Line2D([], [], ls="", marker=".", color="tab:purple",
                          label="plan (dark → light: time)"),
               Rectangle((0, 0), 1, 1, color="0.35", label="wall")]
    if "waypoints" in plans:
        handles.append(plt.Line2D([], [], ls="", marker="x", color="tab:orange",
                                  label="upper-level waypoints (2σ: K_y)"))
    if "success" in plans:
        handles.append(plt.Line2D([], [], ls="", marker="s", color="red",
                                  label="end of a failed plan"))
    fig.legend(handles=handles, loc="lower center", ncol=min(len(handles), 3), fontsize=8,
               frameon=False)
    if title is None and "success" in plans:
        title = (f"Maze2D {maze.name}: {int(np.sum(plans['success'][:n]))} of {n} plans "
                 "shown succeed")
    if title:
        fig.suptitle(title)
    return fig


def plot_plans(plans: dict[str, np.ndarray], path: Path, max_plans: int = 8,
               title: str | None = None) -> Path:
    """PNG of :func:`plans_figure`."""
    fig = plans_figure(plans, max_plans, title)
    fig.tight_layout(rect=(0, 0.08, 1, 1), h_pad=2.0)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


def log_rerun(plans: dict[str, np.ndarray], recording: Any, max_plans: int | None = None) -> None:
    """Log walls (``maze/walls``), starts/goals, plans (``plans/<b>``) and waypoints
    (radius = 2 sigma of ``waypoint_cov`` when present) to a ``rerun.RecordingStream``."""
    import rerun as rr

    maze = maze_of(plans)
    recording.log("maze/walls", rr.Boxes2D(centers=maze.wall_centers,
                                           half_sizes=np.full_like(maze.wall_centers, 0.5),
                                           colors=[90, 90, 90]), static=True)
    n = len(plans["positions"]) if max_plans is None else min(max_plans, len(plans["positions"]))
    recording.log("maze/starts", rr.Points2D(np.asarray(plans["starts"])[:n, :2],
                                             colors=[40, 160, 40], radii=0.08))
    recording.log("maze/goals", rr.Points2D(np.asarray(plans["goals"])[:n],
                                            colors=[220, 40, 40], radii=0.1))
    for b in range(n):
        ok = bool(plans["success"][b]) if "success" in plans else True
        recording.log(f"plans/{b}", rr.LineStrips2D([np.asarray(plans["positions"][b])],
                                                    colors=[40, 120, 220] if ok else [220, 120, 40],
                                                    radii=0.02))
        if "waypoints" in plans:
            wp = np.asarray(plans["waypoints"][b])[:, :2]
            radii = 0.05
            if "waypoint_cov" in plans:
                cov = np.asarray(plans["waypoint_cov"][b])
                var = cov if cov.ndim == 2 else np.diagonal(cov, axis1=-2, axis2=-1)
                radii = 2.0 * np.sqrt(var[:, :2].max(axis=-1))
            recording.log(f"plans/{b}/waypoints", rr.Points2D(wp, radii=radii,
                                                              colors=[240, 160, 30]))
