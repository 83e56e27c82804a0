from __future__ import annotations

import gymnasium as gym
import gymnasium_robotics
import numpy as np
import pytest
from gymnasium_robotics.envs.maze import maps
from gymnasium_robotics.envs.maze.maze import Maze as GymMaze

from hdiff.tasks.maze2d.layouts import GYM_IDS, LAYOUTS, Maze
from hdiff.tasks.maze2d.physics import PointMass

D4RL = {  # d4rl/pointmaze/maze_model.py, rows joined by '\'
    "umaze": "#####\\#GOO#\\###O#\\#OOO#\\#####",
    "medium": "########\\#OO##OO#\\#OO#OOO#\\##OOO###\\#OO#OOO#\\#O#OO#O#\\#OOO#OG#\\########",
    "large": "############\\#OOOO#OOOOO#\\#O##O#O#O#O#\\#OOOOOO#OOO#\\#O####O###O#\\"
             "#OO#O#OOOOO#\\##O#O#O#O###\\#OO#OOO#OGO#\\############",
}
GYM_MAPS = {"umaze": maps.U_MAZE, "medium": maps.MEDIUM_MAZE, "large": maps.LARGE_MAZE}


@pytest.mark.parametrize("name", ["umaze", "medium", "large"])
def test_layouts_match_d4rl_and_gymnasium_robotics(name):
    assert LAYOUTS[name] == D4RL[name]
    maze = Maze(name)
    np.testing.assert_array_equal(maze.walls, np.array(GYM_MAPS[name]) == 1)
    assert maze.walls.shape == {"umaze": (5, 5), "medium": (8, 8), "large": (9, 12)}[name]


@pytest.mark.parametrize("name", ["umaze", "large"])
def test_cell_xy_round_trip_and_gym_frame(name):
    maze = Maze(name)
    gym_maze = GymMaze(GYM_MAPS[name], 1.0, 0.4)
    cells = np.argwhere(np.ones_like(maze.walls))
    xy = maze.cell_to_xy(cells)
    for cell, p in zip(cells, xy, strict=True):
        np.testing.assert_allclose(p, gym_maze.cell_rowcol_to_xy(cell))
    np.testing.assert_array_equal(maze.xy_to_cell(xy), cells)
    jitter = np.random.default_rng(0).uniform(-0.49, 0.49, size=xy.shape)
    np.testing.assert_array_equal(maze.xy_to_cell(xy + jitter), cells)


def test_unknown_maze_names_the_choices():
    with pytest.raises(ValueError, match="umaze"):
        Maze("tiny")


@pytest.mark.parametrize("name", ["umaze", "medium"])
def test_direct_stepping_reproduces_gymnasium_robotics(name):
    gym.register_envs(gymnasium_robotics)
    env = gym.make(GYM_IDS[name])
    obs, _ = env.reset(seed=3)
    ball = PointMass(Maze(name))
    ball.reset(obs["observation"])
    rng = np.random.default_rng(1)
    for _ in range(600):
        a = rng.normal(size=2) * 1.5       # exercises action clipping and wall contacts
        obs, *_ = env.step(a)
        np.testing.assert_allclose(ball.step(a), obs["observation"], rtol=0, atol=1e-12)
    env.close()
