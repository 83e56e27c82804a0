"""EDMP's collision cost for Maze2D (paper Sec. V-B(iii)), differentiable in torch.

cost(tau) = sum over the states p_t and the midpoints (p_t + p_{t+1}) / 2 of
max(0, r - d(p)), with r = 0.1 and d the signed distance to the nearest wall square of the
3x3 cell neighbourhood (formula in :mod:`hdiff.tasks.maze2d.geometry`).
"""

from __future__ import annotations

import torch

from hdiff.tasks.maze2d.geometry import NEIGHBOURS, padded_walls
from hdiff.tasks.maze2d.layouts import Maze
from hdiff.tasks.maze2d.physics import BALL_RADIUS


def wall_distance(maze: Maze, xy: torch.Tensor) -> torch.Tensor:
    """Signed distance (...,) of points (..., 2) to the nearest wall square."""
    walls = torch.as_tensor(padded_walls(maze), device=xy.device)
    nb = torch.as_tensor(NEIGHBOURS, device=xy.device)
    with torch.no_grad():
        row = torch.floor(maze.n_rows / 2 - xy[..., 1]).long()
        col = torch.floor(xy[..., 0] + maze.n_cols / 2).long()
        rows = row[..., None] + nb[:, 0]                                 # (..., 9)
        cols = col[..., None] + nb[:, 1]
        is_wall = walls[(rows + 1).clamp(0, walls.shape[0] - 1),
                        (cols + 1).clamp(0, walls.shape[1] - 1)]
        cx = (cols.to(xy.dtype) + 0.5 - maze.n_cols / 2)
        cy = (maze.n_rows / 2 - rows.to(xy.dtype) - 0.5)
    q = torch.stack([(xy[..., None, 0] - cx).abs(), (xy[..., None, 1] - cy).abs()], -1) - 0.5
    outside = torch.linalg.vector_norm(q.clamp(min=0.0), dim=-1)
    inside = q.max(dim=-1).values.clamp(max=0.0)
    sd = torch.where(is_wall, outside + inside, torch.full_like(outside, float("inf")))
    return sd.min(dim=-1).values


def collision_cost(maze: Maze, traj: torch.Tensor, radius: float = BALL_RADIUS) -> torch.Tensor:
    """(B,) summed penetration depth of states and midpoints of (B, H, >=2) trajectories."""
    pos = traj[..., :2]
    points = torch.cat([pos, 0.5 * (pos[:, 1:] + pos[:, :-1])], dim=1)
    return torch.relu(radius - wall_distance(maze, points)).sum(dim=-1)
