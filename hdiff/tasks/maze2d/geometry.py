"""Distances between the ball and the maze walls (numpy; the torch twin is in ``cost``).

The signed distance of a point p to the unit wall square centred at c is, with
q = |p - c| - 1/2 (per axis),

    sd(p) = || max(q, 0) || + min(max(q_x, q_y), 0),

and the wall distance of p is the minimum over the wall squares of its own cell and its 8
neighbours (cells outside the grid count as walls).  The ball of radius r = 0.1 collides
when that distance is below r; its penetration depth is max(0, r - distance).
"""

from __future__ import annotations

import numpy as np

from hdiff.tasks.maze2d.layouts import Maze
from hdiff.tasks.maze2d.physics import BALL_RADIUS

#: (9, 2) row/col offsets of a cell's 3x3 neighbourhood
NEIGHBOURS = np.array([(dr, dc) for dr in (-1, 0, 1) for dc in (-1, 0, 1)])


def padded_walls(maze: Maze) -> np.ndarray:
    """The wall grid with a one-cell wall border, so 3x3 neighbourhoods never leave it."""
    return np.pad(maze.walls, 1, constant_values=True)


def wall_distance(maze: Maze, xy: np.ndarray) -> np.ndarray:
    """Signed distance (...,) from points (..., 2) to the nearest wall square."""
    xy = np.asarray(xy, dtype=np.float64)
    flat = xy.reshape(-1, 2)
    walls = padded_walls(maze)
    cells = maze.xy_to_cell(flat)                                  # (N, 2) row, col
    nb = cells[:, None, :] + NEIGHBOURS[None]                     # (N, 9, 2)
    rows = np.clip(nb[..., 0] + 1, 0, walls.shape[0] - 1)
    cols = np.clip(nb[..., 1] + 1, 0, walls.shape[1] - 1)
    is_wall = walls[rows, cols]
    centres = maze.cell_to_xy(nb)                                  # (N, 9, 2)
    q = np.abs(flat[:, None, :] - centres) - 0.5
    sd = np.linalg.norm(np.maximum(q, 0.0), axis=-1) + np.minimum(q.max(axis=-1), 0.0)
    sd = np.where(is_wall, sd, np.inf)
    return sd.min(axis=1).reshape(xy.shape[:-1])


def penetration(maze: Maze, xy: np.ndarray, radius: float = BALL_RADIUS) -> np.ndarray:
    """Penetration depth max(0, r - wall distance) of the ball at points (..., 2)."""
    return np.maximum(radius - wall_distance(maze, xy), 0.0)


def densify(positions: np.ndarray, spacing: float) -> np.ndarray:
    """Points along each polyline (H, 2) so consecutive points are <= ``spacing`` apart.

    Every segment is cut into the same number of pieces, enough for its longest one;
    because a signed distance is 1-Lipschitz, no point of the polyline can be more than
    ``spacing / 2`` closer to a wall than the nearest returned point.
    """
    seg = np.diff(positions, axis=0)
    longest = float(np.linalg.norm(seg, axis=-1).max(initial=0.0))
    n_sub = max(2, int(np.ceil(longest / spacing)))
    s = np.arange(n_sub)[None, :, None] / n_sub                    # (1, n_sub, 1)
    pts = positions[:-1, None, :] + s * seg[:, None, :]             # (H-1, n_sub, 2)
    return np.concatenate([pts.reshape(-1, 2), positions[-1:]], axis=0)
