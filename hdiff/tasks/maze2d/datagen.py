"""D4RL / Minari Maze2D data: a PD waypoint controller following BFS cell paths.

Recipe (REFERENCE §3, issue 3 §2), per step t with position p and velocity v:

* a BFS on the grid gives the cell path from the ball's cell to the goal's cell; its
  waypoints are the centres of the cells strictly between those two, each jittered by
  U(-j, j)^2, and the goal itself last;
* a = clip(p_gain (w - p) + d_gain v, -1, 1) + N(0, sigma^2), clipped again to [-1, 1]
  (p_gain = 10, d_gain = -1, sigma = 0.5); the waypoint w advances once |w - p| <= 0.1;
* the stream never resets: when |p - goal| <= 0.45 (gymnasium-robotics' success radius)
  the episode ends there and a new goal (a random other free cell's centre + U(-0.25,
  0.25)^2, more than 0.5 away) starts the next episode from the same state.

The stream is cut into ``n_chunks`` independent chunks, chunk c seeded by
``SeedSequence([seed, c])``; each starts at rest in a random free cell.  The result
depends on ``seed``, ``n_steps`` and ``n_chunks`` only, never on the worker count.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import mujoco
import numpy as np
from tqdm import tqdm

from hdiff.tasks.maze2d.layouts import Maze
from hdiff.tasks.maze2d.physics import MAX_SPEED, PointMass
from hdiff.tasks.workers import WorkerPool

SUCCESS_RADIUS = 0.45


@dataclass(frozen=True)
class GeneratorConfig:
    """Everything besides the seed that determines a generated stream."""

    maze: str
    n_steps: int
    n_chunks: int = 16
    p_gain: float = 10.0
    d_gain: float = -1.0
    action_noise: float = 0.5
    waypoint_threshold: float = 0.1
    waypoint_jitter: float = 0.1
    goal_noise: float = 0.25

    def as_dict(self) -> dict:
        return asdict(self)


@dataclass
class Chunk:
    """One continuous stretch of the stream.

    ``states`` (T+1, 4) and ``actions`` (T, 2): action t moves state t to state t+1;
    ``goals`` (T, 2): the goal pursued by action t; ``ends``: state indices where an
    episode reached its goal (the next episode starts at that same state).
    """

    states: np.ndarray
    actions: np.ndarray
    goals: np.ndarray
    ends: list[int]


def _random_point(maze: Maze, rng: np.random.Generator, noise: float,
                  away_from: np.ndarray | None = None) -> tuple[np.ndarray, tuple[int, int]]:
    """A free cell's centre + U(-noise, noise)^2; with ``away_from``, another cell than that
    point's and more than 0.5 from it (as gymnasium-robotics keeps resets from goals)."""
    cells = maze.free_cells
    if away_from is not None:
        here = maze.xy_to_cell(away_from)
        cells = cells[(cells[:, 0] != here[0]) | (cells[:, 1] != here[1])]
    while True:
        cell = cells[rng.integers(len(cells))]
        xy = maze.cell_to_xy(cell) + rng.uniform(-noise, noise, size=2)
        if away_from is None or np.linalg.norm(xy - away_from) > 0.5:
            return xy, (int(cell[0]), int(cell[1]))


def _waypoints(maze: Maze, pos: np.ndarray, goal: np.ndarray, goal_cell: tuple[int, int],
               rng: np.random.Generator, jitter: float) -> list[tuple[float, float]]:
    cell = maze.xy_to_cell(pos)
    path = maze.bfs_path((int(cell[0]), int(cell[1])), goal_cell)[1:-1]
    centres = maze.cell_to_xy(np.array(path).reshape(-1, 2))
    centres = centres + rng.uniform(-jitter, jitter, size=centres.shape)
    return [(float(x), float(y)) for x, y in centres] + [(float(goal[0]), float(goal[1]))]


def simulate_chunk(cfg: GeneratorConfig, seed: int, chunk: int, n_steps: int) -> Chunk:
    """Run the controller for ``n_steps`` steps from a random free cell at rest."""
    maze = Maze(cfg.maze)
    ball = PointMass(maze)
    model, data = ball.model, ball.data
    rng = np.random.default_rng(np.random.SeedSequence([seed, chunk]))
    noise = rng.normal(0.0, cfg.action_noise, size=(n_steps, 2))
    start, _ = _random_point(maze, rng, cfg.goal_noise)
    states = np.empty((n_steps + 1, 4))
    actions = np.empty((n_steps, 2))
    goals = np.empty((n_steps, 2))
    ends: list[int] = []
    states[0] = ball.reset(np.r_[start, 0.0, 0.0])
    goal, goal_cell = _random_point(maze, rng, cfg.goal_noise, away_from=start)
    wps = _waypoints(maze, start, goal, goal_cell, rng, cfg.waypoint_jitter)
    k = 0
    gx, gy = float(goal[0]), float(goal[1])
    kp, kd, thr2 = cfg.p_gain, cfg.d_gain, cfg.waypoint_threshold ** 2
    r2 = SUCCESS_RADIUS ** 2
    qpos, qvel, ctrl = data.qpos, data.qvel, data.ctrl
    for t in range(n_steps):
        x, y, vx, vy = qpos[0], qpos[1], qvel[0], qvel[1]
        wx, wy = wps[k]
        if k < len(wps) - 1 and (wx - x) ** 2 + (wy - y) ** 2 <= thr2:
            k += 1
            wx, wy = wps[k]
        ax = min(max(kp * (wx - x) + kd * vx, -1.0), 1.0) + noise[t, 0]
        ay = min(max(kp * (wy - y) + kd * vy, -1.0), 1.0) + noise[t, 1]
        ax, ay = min(max(ax, -1.0), 1.0), min(max(ay, -1.0), 1.0)
        actions[t] = ax, ay
        goals[t] = gx, gy
        np.clip(qvel, -MAX_SPEED, MAX_SPEED, out=qvel)
        ctrl[0], ctrl[1] = ax, ay
        mujoco.mj_step(model, data)
        states[t + 1] = qpos[0], qpos[1], qvel[0], qvel[1]
        if (qpos[0] - gx) ** 2 + (qpos[1] - gy) ** 2 <= r2:
            ends.append(t + 1)
            goal, goal_cell = _random_point(maze, rng, cfg.goal_noise,
                                            away_from=states[t + 1, :2])
            gx, gy = float(goal[0]), float(goal[1])
            wps = _waypoints(maze, states[t + 1, :2], goal, goal_cell, rng, cfg.waypoint_jitter)
            k = 0
    return Chunk(states, actions, goals, ends)


def _chunk_sizes(n_steps: int, n_chunks: int) -> list[int]:
    base, extra = divmod(n_steps, n_chunks)
    return [base + (c < extra) for c in range(n_chunks) if base + (c < extra) > 0]


def _simulate_job(job: tuple[GeneratorConfig, int, int, int]) -> Chunk:
    return simulate_chunk(*job)


def simulate(cfg: GeneratorConfig, seed: int, workers: int = 1,
             progress: bool = True) -> list[Chunk]:
    """All chunks of the stream, in chunk order, using ``workers`` processes."""
    if cfg.n_steps < 1:
        raise ValueError(f"n_steps must be positive, got {cfg.n_steps}; pass n_steps=1000000")
    sizes = _chunk_sizes(cfg.n_steps, cfg.n_chunks)
    chunks: list[Chunk] = []
    with tqdm(total=cfg.n_steps, unit="step", desc=f"maze2d-{cfg.maze}",
              disable=not progress) as bar:   # closed (its line ended) on Ctrl-C too
        if workers <= 1:
            for c, n in enumerate(sizes):
                chunks.append(simulate_chunk(cfg, seed, c, n))
                bar.update(n)
        else:
            jobs = [(cfg, seed, c, n) for c, n in enumerate(sizes)]
            with WorkerPool(workers) as pool:
                for chunk, n in zip(pool.imap(_simulate_job, jobs), sizes, strict=True):
                    chunks.append(chunk)
                    bar.update(n)
    return chunks


@dataclass
class Episode:
    """One goal-reaching episode in Minari's layout: ``states`` (T+1, 4), ``actions``
    (T, 2), ``goal`` (2,), ``success`` whether it ended at its goal."""

    states: np.ndarray
    actions: np.ndarray
    goal: np.ndarray
    success: bool


def split_episodes(chunks: list[Chunk]) -> list[Episode]:
    """Cut each chunk at its goal arrivals (the last piece of a chunk may be unfinished)."""
    episodes: list[Episode] = []
    for ch in chunks:
        bounds = [0, *ch.ends]
        if bounds[-1] < len(ch.actions):
            bounds.append(len(ch.actions))
        for a, b in zip(bounds[:-1], bounds[1:], strict=True):
            episodes.append(Episode(ch.states[a:b + 1], ch.actions[a:b], ch.goals[b - 1],
                                    success=b in ch.ends))
    return episodes
