"""Pictures of Maze2D plans: matplotlib PNGs and Rerun recordings.

:func:`draw_plan` returns what it drew, keyed by role (:data:`LABELS`), so a figure's
legend names only things that are visible in it.  A failed plan shows where it fails by
the scorer's own rules (:mod:`metrics`): the first point of its densified polyline where
the ball penetrates a wall, and, when its end misses the goal, its end.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Ellipse, Rectangle  # noqa: E402

from hdiff.tasks.maze2d.geometry import densify, penetration  # noqa: E402
from hdiff.tasks.maze2d.layouts import Maze  # noqa: E402
from hdiff.tasks.maze2d.metrics import (  # noqa: E402
    CHECK_SPACING,
    COLLISION_TOLERANCE,
    GOAL_TOLERANCE,
    maze_of,
)

#: a 2σ ellipse whose larger semi-axis (world units) is below this hides under its
#: waypoint's marker: it is not drawn, and the legend gives the σ instead
MIN_VISIBLE_2SIGMA = 0.05

#: legend text of every role :func:`draw_plan` can draw
LABELS = {"start": "start", "goal": "goal", "plan": "plan (dark → light: time)",
          "wall": "wall", "waypoints": "upper-level waypoints",
          "ellipse": "2σ ellipse of K_y", "crossing": "first wall crossing",
          "missed": "end of a plan that misses the goal"}


def draw_maze(ax: Any, maze: Maze) -> Rectangle:
    """Draw the wall squares of ``maze`` on a matplotlib axis (world coordinates); returns
    one of them (a legend handle)."""
    patches = [ax.add_patch(Rectangle((x - 0.5, y - 0.5), 1.0, 1.0, color="0.35", lw=0,
                                      antialiased=False)) for x, y in maze.wall_centers]
    x0, x1, y0, y1 = maze.extent
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
    return patches[0]


def _cov_ellipse(mean: np.ndarray, cov: np.ndarray, color: Any) -> Ellipse:
    """The 2-sigma ellipse of a 2x2 covariance (or a (2,) diagonal)."""
    cov = np.diag(cov) if np.ndim(cov) == 1 else np.asarray(cov)
    vals, vecs = np.linalg.eigh(cov)
    angle = np.degrees(np.arctan2(vecs[1, -1], vecs[0, -1]))
    w, h = 4.0 * np.sqrt(np.maximum(vals[::-1], 0.0))
    return Ellipse(mean, w, h, angle=angle, fill=False, color=color, lw=0.8)


def waypoint_sigmas(cov: np.ndarray) -> np.ndarray:
    """(n_wp,) σ along the major axis of each waypoint's position covariance, given as
    (n_wp, 2, 2) matrices or (n_wp, 2) diagonals."""
    cov = np.asarray(cov, dtype=np.float64)
    var = cov if cov.ndim == 2 else np.linalg.eigvalsh(cov)
    return np.sqrt(np.maximum(var[:, :2], 0.0).max(axis=-1))


def first_wall_crossing(maze: Maze, positions: np.ndarray) -> np.ndarray | None:
    """The first point of the plan's polyline, densified as the scorer does, where the
    ball penetrates a wall by more than the collision tolerance; None if it never does."""
    pts = densify(np.asarray(positions, dtype=np.float64), CHECK_SPACING)
    hit = np.flatnonzero(penetration(maze, pts) > COLLISION_TOLERANCE)
    return pts[hit[0]] if len(hit) else None


def misses_goal(positions: np.ndarray, goal: np.ndarray) -> bool:
    """Whether the plan's last position lies farther than the goal tolerance from ``goal``."""
    return bool(np.linalg.norm(np.asarray(positions)[-1] - np.asarray(goal)[:2])
                > GOAL_TOLERANCE)


def _draw_waypoints(ax: Any, plans: Mapping[str, np.ndarray], b: int, marker_scale: float
                    ) -> dict[str, Any]:
    """The upper-level waypoints of plan ``b`` (x) and their 2σ ellipses where visible."""
    wp = np.asarray(plans["waypoints"][b])
    drawn = {"waypoints": ax.plot(wp[:, 0], wp[:, 1], "x", color="tab:orange",
                                  ms=6 * marker_scale)[0]}
    if "waypoint_cov" in plans:
        cov = np.asarray(plans["waypoint_cov"][b])
        for k, sigma in enumerate(waypoint_sigmas(cov)):
            if 2.0 * sigma >= MIN_VISIBLE_2SIGMA:
                drawn["ellipse"] = ax.add_patch(_cov_ellipse(wp[k, :2], cov[k], "tab:orange"))
    return drawn


def _draw_failure(ax: Any, maze: Maze, pos: np.ndarray, goal: np.ndarray,
                  marker_scale: float) -> dict[str, Any]:
    """Where a failed plan fails: its first wall crossing (X) and, if it misses the goal,
    its end (open square)."""
    drawn = {}
    hit = first_wall_crossing(maze, pos)
    if hit is not None:
        drawn["crossing"] = ax.plot(*hit, "X", color="red", mec="k", mew=0.6,
                                    ms=9 * marker_scale, zorder=5)[0]
    if misses_goal(pos, goal):
        drawn["missed"] = ax.plot(*pos[-1], "s", mfc="none", mec="red", mew=1.5,
                                  ms=7 * marker_scale, zorder=5)[0]
    return drawn


def draw_plan(ax: Any, maze: Maze, plans: Mapping[str, np.ndarray], b: int,
              marker_scale: float = 1.0) -> dict[str, Any]:
    """Plan ``b`` on the maze: path (coloured by time), start (o), goal (*), waypoints (x)
    with the 2σ ellipses of ``waypoint_cov`` ((B, n_wp, 2[, 2])) that are visible
    (:data:`MIN_VISIBLE_2SIGMA`); a plan whose ``success`` is False gets its first wall
    crossing (red X) and, if it misses the goal, its end (red square).  Returns
    {role: artist} of what was drawn (roles: :data:`LABELS`)."""
    drawn = {"wall": draw_maze(ax, maze)}
    pos = np.asarray(plans["positions"][b])
    drawn["plan"] = ax.scatter(pos[:, 0], pos[:, 1], c=np.linspace(0, 1, len(pos)),
                               cmap="viridis", s=3 * marker_scale)
    drawn["start"] = ax.plot(*plans["starts"][b][:2], "o", color="tab:green",
                             ms=7 * marker_scale)[0]
    drawn["goal"] = ax.plot(*plans["goals"][b][:2], "*", color="tab:red",
                            ms=11 * marker_scale)[0]
    if "waypoints" in plans:
        drawn |= _draw_waypoints(ax, plans, b, marker_scale)
    if "success" in plans and not bool(plans["success"][b]):
        drawn |= _draw_failure(ax, maze, pos, plans["goals"][b], marker_scale)
    return drawn


def _sigma_range(sigmas: np.ndarray) -> str:
    """'σ = a' or 'σ a–b' (2 significant digits)."""
    lo, hi = f"{sigmas.min():.2g}", f"{sigmas.max():.2g}"
    return f"σ = {lo}" if lo == hi else f"σ {lo}–{hi}"


def plan_legend_entries(drawn: Iterable[Mapping[str, Any]],
                        shown: Iterable[tuple[Mapping[str, np.ndarray], int]]
                        ) -> tuple[list[Any], list[str]]:
    """Legend (handles, labels) of the roles drawn in any panel, in :data:`LABELS` order;
    ``shown`` lists the (plans, b) drawn, whose ``waypoint_cov`` gives the σ of the
    ellipses drawn and of those too small to draw."""
    handles: dict[str, Any] = {}
    for panel in drawn:
        for role, artist in panel.items():
            handles.setdefault(role, artist)
    sigmas = np.concatenate([waypoint_sigmas(p["waypoint_cov"][b]) for p, b in shown
                             if "waypoints" in p and "waypoint_cov" in p] or [np.zeros(0)])
    visible = 2.0 * sigmas >= MIN_VISIBLE_2SIGMA
    labels = dict(LABELS)
    if visible.any():
        labels["ellipse"] += f" ({_sigma_range(sigmas[visible])})"
    if (~visible).any():
        labels["waypoints"] += (f" (K_y {_sigma_range(sigmas[~visible])}: 2σ under the "
                                "marker, not drawn)")
    roles = [r for r in LABELS if r in handles]
    return [handles[r] for r in roles], [labels[r] for r in roles]


def plans_figure(plans: dict[str, np.ndarray], max_plans: int = 8, title: str | None = None):
    """Figure of up to ``max_plans`` plans, each drawn by :func:`draw_plan` and titled
    success or failure, with one legend of what was drawn; the default title counts the
    successes."""
    maze = maze_of(plans)
    n = min(max_plans, len(plans["positions"]))
    cols = min(n, 4)
    rows = int(np.ceil(n / cols))
    scale = 2.5 + 0.2 * max(maze.n_cols, maze.n_rows)
    fig, axes = plt.subplots(rows, cols, figsize=(scale * cols, scale * rows + 0.8),
                             squeeze=False, layout="constrained")
    fig.get_layout_engine().set(h_pad=0.15)
    drawn = []
    for b, ax in enumerate(axes.ravel()):
        if b >= n:
            ax.axis("off")
            continue
        drawn.append(draw_plan(ax, maze, plans, b))
        ax.set_xlabel("x")
        ax.set_ylabel("y")
        if "success" in plans:
            ok = bool(plans["success"][b])
            ax.set_title(f"plan {b}: {'success' if ok else 'failure'}", fontsize=9,
                         color="tab:green" if ok else "tab:red")
    handles, labels = plan_legend_entries(drawn, [(plans, b) for b in range(n)])
    fig.legend(handles, labels, loc="outside lower center", ncol=min(len(handles), 3),
               fontsize=8, frameon=False)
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
