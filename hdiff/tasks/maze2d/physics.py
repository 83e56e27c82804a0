"""The PointMaze MuJoCo model of gymnasium-robotics ``PointMaze_*-v3``, stepped directly.

The model is gymnasium-robotics' ``point.xml`` with one box geom per wall cell, built the
way ``gymnasium_robotics.envs.maze.maze.Maze.make_maze`` builds it (unit cells, height 0.4),
but in memory, so parallel workers never share a temporary file.  :func:`step` is
``PointEnv.step``: clip the action to [-1, 1], clip the velocity to +-5, ``mj_step``
(Euler, dt = 0.01, so p_{t+1} = p_t + dt v_{t+1}).  ``tests/tasks/maze2d`` checks that it
reproduces ``gymnasium.make("PointMaze_*-v3")`` step for step.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import gymnasium_robotics
import mujoco
import numpy as np

from hdiff.tasks.maze2d.layouts import Maze

MAZE_HEIGHT = 0.4
BALL_RADIUS = 0.1
MAX_SPEED = 5.0
DT = 0.01

_POINT_XML = Path(gymnasium_robotics.__file__).parent / "envs" / "assets" / "point" / "point.xml"


def build_model(maze: Maze) -> mujoco.MjModel:
    """The PointMaze MuJoCo model of ``maze``."""
    tree = ET.parse(_POINT_XML)
    world = tree.find(".//worldbody")
    for (r, c), (x, y) in zip(maze.wall_cells, maze.wall_centers, strict=True):
        ET.SubElement(world, "geom", name=f"block_{r}_{c}", pos=f"{x} {y} {MAZE_HEIGHT / 2}",
                      size=f"0.5 0.5 {MAZE_HEIGHT / 2}", type="box", material="",
                      contype="1", conaffinity="1", rgba="0.7 0.5 0.3 1.0")
    ET.SubElement(world, "site", name="target", pos=f"0 0 {MAZE_HEIGHT / 2}", size="0.2",
                  rgba="1 0 0 0.7", type="sphere")
    return mujoco.MjModel.from_xml_string(ET.tostring(tree.getroot(), encoding="unicode"))


class PointMass:
    """One simulated ball: ``reset`` to a state, ``step`` with an action, read ``state``."""

    def __init__(self, maze: Maze, model: mujoco.MjModel | None = None):
        self.model = model if model is not None else build_model(maze)
        self.data = mujoco.MjData(self.model)

    def reset(self, state: np.ndarray) -> np.ndarray:
        """Set (x, y, vx, vy) and return it (``MujocoEnv.set_state``)."""
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[:] = state[:2]
        self.data.qvel[:] = state[2:4]
        mujoco.mj_forward(self.model, self.data)
        return self.state

    @property
    def state(self) -> np.ndarray:
        return np.concatenate([self.data.qpos, self.data.qvel])

    def step(self, action: np.ndarray) -> np.ndarray:
        """One ``PointEnv.step``; returns the new (x, y, vx, vy)."""
        np.clip(self.data.qvel, -MAX_SPEED, MAX_SPEED, out=self.data.qvel)
        self.data.ctrl[:] = np.clip(action, -1.0, 1.0)
        mujoco.mj_step(self.model, self.data)
        return self.state
