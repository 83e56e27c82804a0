"""Rule keys (``upper_run=graph``): waypoints along the shortest free-cell path, at the
constant speed that reaches the goal at H − 1, never through a wall."""

from __future__ import annotations

import numpy as np
import pytest

from hdiff.planners.rule_upper import RuleUpper
from hdiff.tasks.maze2d.graph_keys import graph_waypoints, path_polyline
from hdiff.tasks.maze2d.layouts import Maze
from hdiff.tasks.maze2d.metrics import max_penetration
from tests.tasks.maze2d.conftest import make_task


def test_the_umaze_path_goes_round_the_wall_at_constant_speed():
    maze = Maze("umaze")
    start, goal = maze.cell_to_xy(np.array([1, 1])), maze.cell_to_xy(np.array([3, 1]))
    np.testing.assert_allclose(path_polyline(maze, start, goal),
                               [[-1, 1], [0, 1], [1, 1], [1, 0], [1, -1], [0, -1], [-1, -1]])
    times = np.array([0, 21, 64, 127])                  # arc lengths 0, 0.99, 3.02, 6 of L = 6
    wps = graph_waypoints(maze, start[None], goal[None], times, 128, 0.01)[0]
    speed = 6.0 / (127 * 0.01)
    np.testing.assert_allclose(wps[:, :2], [[-1, 1], [-1 + 6 * 21 / 127, 1],
                                            [1, -(6 * 64 / 127 - 3)], [-1, -1]], atol=1e-5)
    np.testing.assert_allclose(wps[:, 2:], [[speed, 0], [speed, 0], [0, -speed],
                                            [-speed, 0]], atol=1e-4)


def test_start_and_goal_in_one_cell_is_the_straight_line():
    maze = Maze("umaze")
    wps = graph_waypoints(maze, np.array([[-1.2, 1.1]]), np.array([[-0.8, 0.9]]),
                          np.array([0, 127]), 128, 0.01)[0]
    np.testing.assert_allclose(wps[:, :2], [[-1.2, 1.1], [-0.8, 0.9]], atol=1e-6)


@pytest.mark.parametrize("name", ["medium", "large"])
def test_the_polyline_never_enters_a_wall(name):
    maze = Maze(name)
    rng = np.random.default_rng(0)
    free = maze.free_cells
    for _ in range(50):
        a, b = free[rng.choice(len(free), 2, replace=False)]
        start = maze.cell_to_xy(a) + rng.uniform(-0.3, 0.3, 2)
        goal = maze.cell_to_xy(b) + rng.uniform(-0.3, 0.3, 2)
        line = path_polyline(maze, start, goal)
        assert max_penetration(maze, line[None])[0] <= 0.0
        assert len(line) - 1 == len(maze.bfs_path(tuple(a), tuple(b))) - 1


def test_the_rule_is_an_upper_level_of_the_task():
    task = make_task("medium")
    ev = task.eval_conditions(6)
    upper = RuleUpper(task, "graph", {"key_var": [[1.0]]})
    keys = upper.sample(ev["upper_cond"])
    assert keys.shape == (6, task.spec.n_waypoints, 4)
    np.testing.assert_array_equal(keys, task.rule_keys("graph", ev["upper_cond"]))
    assert upper.calibration == {"key_var": [[1.0]]} and upper.reference()["run_id"] == "graph"
    with pytest.raises(ValueError, match="unknown key rule 'grpah'"):
        RuleUpper(task, "grpah")
