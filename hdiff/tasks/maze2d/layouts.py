"""The D4RL maze layouts and gymnasium-robotics' coordinate frame (our frame).

A layout is D4RL's string: ``#`` wall, ``O`` free, ``G`` D4RL's fixed-goal cell (free),
rows separated by ``\\``.  Cell (row r, col c) of an ``n_rows x n_cols`` grid is the unit
square centred at

    x = (c + 0.5) - n_cols / 2,        y = n_rows / 2 - (r + 0.5),

so x grows with the column, y shrinks with the row, and the maze is centred on the origin.
"""

from __future__ import annotations

from collections import deque
from functools import cached_property

import numpy as np

#: D4RL / gymnasium-robotics layouts (REFERENCE §3)
LAYOUTS: dict[str, str] = {
    "umaze": "#####\\#GOO#\\###O#\\#OOO#\\#####",
    "medium": "########\\#OO##OO#\\#OO#OOO#\\##OOO###\\#OO#OOO#\\#O#OO#O#\\#OOO#OG#\\########",
    "large": "############\\#OOOO#OOOOO#\\#O##O#O#O#O#\\#OOOOOO#OOO#\\#O####O###O#"
             "\\#OO#O#OOOOO#\\##O#O#O#O###\\#OO#OOO#OGO#\\############",
}

#: gymnasium-robotics environment ids of the same mazes
GYM_IDS: dict[str, str] = {
    "umaze": "PointMaze_UMaze-v3",
    "medium": "PointMaze_Medium-v3",
    "large": "PointMaze_Large-v3",
}

#: D4RL episode lengths, used by the closed-loop evaluation
MAX_EPISODE_STEPS: dict[str, int] = {"umaze": 300, "medium": 600, "large": 800}

#: D4RL reference returns (min, max) for the normalised score 100 (R - min) / (max - min)
REF_SCORES: dict[str, tuple[float, float]] = {
    "umaze": (23.85, 161.86),
    "medium": (13.13, 277.39),
    "large": (6.7, 273.99),
}


class Maze:
    """A grid maze in world coordinates (see the module docstring)."""

    def __init__(self, name: str):
        if name not in LAYOUTS:
            raise ValueError(f"unknown maze {name!r}; use one of {sorted(LAYOUTS)} "
                             "(the task config's `maze` field)")
        self.name = name
        rows = LAYOUTS[name].split("\\")
        #: (n_rows, n_cols) bool, True = wall
        self.walls = np.array([[ch == "#" for ch in row] for row in rows], dtype=bool)
        self.n_rows, self.n_cols = self.walls.shape

    # ---- coordinates -----------------------------------------------------------------
    def cell_to_xy(self, cells: np.ndarray) -> np.ndarray:
        """Cell centres (..., 2) [x, y] of integer cells (..., 2) [row, col]."""
        cells = np.asarray(cells, dtype=np.float64)
        x = cells[..., 1] + 0.5 - self.n_cols / 2
        y = self.n_rows / 2 - (cells[..., 0] + 0.5)
        return np.stack([x, y], axis=-1)

    def xy_to_cell(self, xy: np.ndarray) -> np.ndarray:
        """Integer cells (..., 2) [row, col] containing the points (..., 2) [x, y]."""
        xy = np.asarray(xy, dtype=np.float64)
        row = np.floor(self.n_rows / 2 - xy[..., 1])
        col = np.floor(xy[..., 0] + self.n_cols / 2)
        return np.stack([row, col], axis=-1).astype(np.int64)

    # ---- cells -----------------------------------------------------------------------
    @cached_property
    def free_cells(self) -> np.ndarray:
        """(n_free, 2) [row, col] of all free cells, row-major."""
        return np.argwhere(~self.walls)

    @cached_property
    def wall_cells(self) -> np.ndarray:
        """(n_wall, 2) [row, col] of all wall cells, row-major."""
        return np.argwhere(self.walls)

    @cached_property
    def wall_centers(self) -> np.ndarray:
        """(n_wall, 2) world centres of the unit wall squares."""
        return self.cell_to_xy(self.wall_cells)

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """(x_min, x_max, y_min, y_max) of the whole grid."""
        return (-self.n_cols / 2, self.n_cols / 2, -self.n_rows / 2, self.n_rows / 2)

    def bfs_path(self, start: tuple[int, int], goal: tuple[int, int]) -> list[tuple[int, int]]:
        """Shortest 4-connected cell path from ``start`` to ``goal`` (both included)."""
        for cell in (start, goal):
            if self.walls[cell]:
                raise ValueError(f"cell {cell} of maze {self.name!r} is a wall; "
                                 "pass free cells (Maze.free_cells)")
        parent: dict[tuple[int, int], tuple[int, int] | None] = {start: None}
        queue = deque([start])
        while queue:
            cell = queue.popleft()
            if cell == goal:
                break
            r, c = cell
            for nxt in ((r - 1, c), (r + 1, c), (r, c - 1), (r, c + 1)):
                if not self.walls[nxt] and nxt not in parent:
                    parent[nxt] = cell
                    queue.append(nxt)
        path = [goal]
        while parent[path[-1]] is not None:
            path.append(parent[path[-1]])
        return path[::-1]
