"""Key states from a rule: waypoints along the shortest path through the maze's free cells.

The paper's lower level "is agnostic to how the key states are obtained — be it
rule-based, model-based, or learned"; this is the rule for Maze2D (``upper_run=graph``).
For a start p_0 and a goal g:

- the 4-connected shortest cell path from p_0's cell to g's cell (BFS,
  :meth:`~hdiff.tasks.maze2d.layouts.Maze.bfs_path`);
- the polyline p_0 → the centres of the cells strictly between → g.  Each segment joins
  two edge-adjacent free cells (the first starts inside the start cell, the last ends
  inside the goal cell), so no segment crosses a wall;
- traversed at the one constant speed v = L / ((H − 1) Δt) that reaches g at t = H − 1
  (L the polyline's length): the waypoint at key time t_k is the point at arc length
  L t_k / (H − 1), its velocity v times the unit direction of the segment it lies on.
"""

from __future__ import annotations

import numpy as np

from hdiff.tasks.maze2d.layouts import Maze


def path_polyline(maze: Maze, start: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """(m, 2) vertices: ``start``, the centres of the path's inner cells, ``goal``."""
    a, b = (tuple(int(v) for v in maze.xy_to_cell(p)) for p in (start, goal))
    cells = maze.bfs_path(a, b)[1:-1]
    inner = maze.cell_to_xy(np.array(cells)) if cells else np.zeros((0, 2))
    return np.concatenate([np.asarray(start, float)[None], inner, np.asarray(goal, float)[None]])


def along(polyline: np.ndarray, fractions: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Points (k, 2) at ``fractions`` of the polyline's length, the unit direction (k, 2)
    of the segment each lies on, and the length L.  Segments have non-zero length: the
    vertices lie in distinct cells, except a start and goal in one cell (one segment)."""
    seg = np.diff(polyline, axis=0)
    lengths = np.linalg.norm(seg, axis=1)
    total = float(lengths.sum())
    if total == 0.0:
        k = len(fractions)
        return np.repeat(polyline[:1], k, 0), np.zeros((k, 2)), 0.0
    ends = np.cumsum(lengths)
    s = np.clip(np.asarray(fractions, float), 0.0, 1.0) * total
    idx = np.minimum(np.searchsorted(ends, s, side="left"), len(seg) - 1)
    start_s = ends[idx] - lengths[idx]
    direction = seg[idx] / lengths[idx, None]
    points = polyline[idx] + direction * (s - start_s)[:, None]
    return points, direction, total


def graph_waypoints(maze: Maze, starts: np.ndarray, goals: np.ndarray, times: np.ndarray,
                    horizon: int, dt: float) -> np.ndarray:
    """(B, n_wp, 4) waypoints (x, y, vx, vy) at key ``times`` (the inner key times) for
    start positions (B, ≥2) and goal positions (B, 2); see the module docstring."""
    fractions = np.asarray(times, float) / (horizon - 1)
    out = np.zeros((len(starts), len(fractions), 4))
    for b, (start, goal) in enumerate(zip(np.asarray(starts)[:, :2], np.asarray(goals),
                                          strict=True)):
        points, direction, length = along(path_polyline(maze, start, goal), fractions)
        out[b, :, :2] = points
        out[b, :, 2:] = direction * length / ((horizon - 1) * dt)
    return out.astype(np.float32)
