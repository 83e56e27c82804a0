from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.stats import norm

from hdiff.tasks.maze2d.cost import collision_cost
from hdiff.tasks.maze2d.geometry import densify, penetration, wall_distance
from hdiff.tasks.maze2d.layouts import Maze
from hdiff.tasks.maze2d.metrics import (
    error_calibration,
    max_penetration,
    score,
    spread_detection,
    step_penetration,
    success,
    waypoint_report,
)

UMAZE = Maze("umaze")


def plans_of(positions: np.ndarray, goal: np.ndarray, maze: str = "umaze") -> dict:
    pos = np.asarray(positions, dtype=np.float64)[None]
    vel = np.gradient(pos, 0.01, axis=1)
    return {"positions": pos, "velocities": vel, "starts": np.c_[pos[:, 0], vel[:, 0]],
            "goals": np.asarray(goal, dtype=np.float64)[None], "maze": np.array(maze)}


def line(a, b, n: int = 128) -> np.ndarray:
    s = np.linspace(0.0, 1.0, n)[:, None]
    return (1 - s) * np.asarray(a, float) + s * np.asarray(b, float)


def smoothed_bfs_path(maze: Maze, start, goal, n: int = 256) -> np.ndarray:
    cells = maze.bfs_path(start, goal)
    pts = maze.cell_to_xy(np.array(cells))
    dense = np.concatenate([line(a, b, 40)[:-1] for a, b in zip(pts[:-1], pts[1:], strict=True)]
                           + [pts[-1:]])
    kernel = np.ones(15) / 15                     # moving average cuts corners inside the cells
    padded = np.pad(dense, ((7, 7), (0, 0)), mode="edge")
    smooth = np.stack([np.convolve(padded[:, d], kernel, "valid") for d in range(2)], -1)
    idx = np.linspace(0, len(smooth) - 1, n)
    return np.stack([np.interp(idx, np.arange(len(smooth)), smooth[:, d]) for d in range(2)], -1)


def test_wall_distance_known_values():
    # umaze: row 2 = "###O#"; cell (1, 1) is free, centred at (-1, 1); wall (2, 1) below it
    np.testing.assert_allclose(wall_distance(UMAZE, np.array([[-1.0, 1.0]])), [0.5])
    np.testing.assert_allclose(wall_distance(UMAZE, np.array([[-1.0, 0.6]])), [0.1])
    # inside the wall square (2, 1) centred at (-1, 0), 0.3 from its top edge
    np.testing.assert_allclose(wall_distance(UMAZE, np.array([[-1.0, 0.2]])), [-0.3])
    # corner of wall (2, 2) at (0.5, 0.5) seen diagonally from the free cell (1, 3)
    np.testing.assert_allclose(wall_distance(UMAZE, np.array([[0.6, 0.6]])), [np.sqrt(0.02)])


def test_straight_line_through_a_wall_fails():
    plans = plans_of(line((-1.0, 1.0), (-1.0, -1.0)), (-1.0, -1.0))
    assert not success(plans)[0]
    assert score(plans)["collision_rate"] == 1.0


def test_smoothed_bfs_path_succeeds():
    path = smoothed_bfs_path(UMAZE, (1, 1), (3, 1))
    plans = plans_of(path, path[-1])
    assert success(plans)[0]
    large = Maze("large")
    path = smoothed_bfs_path(large, (1, 1), (7, 9), n=384)
    assert success(plans_of(path, path[-1] + [0.3, 0.3], "large"))[0]


def test_corner_graze_between_samples_fails():
    # the two samples lie 0.4 from the wall square of umaze's cell (2, 2), but the segment
    # between them passes 0.07 from its corner (0.5, 0.5): the ball (r = 0.1) clips it
    a, b = np.array([0.2, 0.9]), np.array([0.9, 0.2])
    assert penetration(UMAZE, np.stack([a, b])).max() == 0.0
    path = np.concatenate([line((-1.0, 1.0), a, 64), line(b, (1.0, -0.2), 64)])
    assert np.linalg.norm(np.diff(path, axis=0), axis=-1).max() > 0.8
    plans = plans_of(path, path[-1])
    assert np.linalg.norm(plans["positions"][0, -1] - plans["goals"][0]) == 0.0
    assert not success(plans)[0]
    mid = 0.5 * (a + b)
    assert penetration(UMAZE, mid[None])[0] > 0.0


def test_ending_short_of_the_goal_fails_and_tolerance_counts():
    path = smoothed_bfs_path(UMAZE, (1, 1), (3, 1))
    goal_far = path[-1] + np.array([0.6, 0.0])
    goal_near = path[-1] + np.array([0.45, 0.0])
    assert not success(plans_of(path, goal_far))[0]
    assert success(plans_of(path, goal_near))[0]
    assert success(plans_of(path, goal_far), goal_tolerance=0.7)[0]


def test_roughness_and_velocity_mae_known_answers():
    pos = line((-1.0, 1.0), (1.0, 1.0), 101)            # steps of 0.02 along x
    plans = plans_of(pos, pos[-1])
    plans["velocities"] = np.zeros_like(plans["positions"])
    plans["velocities"][..., 0] = 1.0                   # finite difference says 2.0 units/s
    m = score(plans)
    assert m["roughness"] == pytest.approx(0.02)
    assert m["velocity_mae"] == pytest.approx(0.5)      # |1 - 2| on x, 0 on y, averaged
    assert m["success_rate"] == 1.0


def test_waypoint_collision_rate_counts_plans_with_a_waypoint_in_a_wall():
    path = smoothed_bfs_path(UMAZE, (1, 1), (3, 1))
    one = plans_of(path, path[-1])
    assert "waypoint_collision_rate" not in score(one)
    plans = {k: v if k == "maze" else np.repeat(v, 2, axis=0) for k, v in one.items()}
    free = path[[40, 120, 200]]
    inside = free.copy()
    inside[1] = (-1.0, 0.2)                             # 0.3 deep in wall (2, 1)
    plans["waypoints"] = np.concatenate([np.stack([free, inside]), np.zeros((2, 3, 2))], -1)
    assert score(plans)["waypoint_collision_rate"] == 0.5


def test_diagnostics_on_hand_built_plans():
    """Two plans along the same free path: the second starts 0.3 off its start, has a
    waypoint 0.3 deep in a wall and runs 0.2 to the side of its prior; only the first
    succeeds (the second's goal is missed by 0.6)."""
    path = smoothed_bfs_path(UMAZE, (1, 1), (3, 1))
    one = plans_of(path, path[-1])
    plans = {k: v if k == "maze" else np.repeat(v, 2, axis=0) for k, v in one.items()}
    plans["starts"][1, :2] += (0.3, 0.0)
    plans["goals"][1] += (0.0, 0.6)
    free = path[[40, 120, 200]]
    inside = free.copy()
    inside[1] = (-1.0, 0.2)
    plans["waypoints"] = np.concatenate([np.stack([free, inside]), np.zeros((2, 3, 2))], -1)
    plans["prior_positions"] = plans["positions"].copy()
    plans["prior_positions"][1, :, 1] += 0.2
    m = score(plans)
    assert m["success_rate"] == 0.5
    assert m["start_error"] == pytest.approx(0.15)              # mean of 0 and 0.3
    assert m["success_rate_wp_free"] == 1.0 and m["success_rate_wp_in_wall"] == 0.0
    assert m["plan_prior_rms"] == pytest.approx(0.1)            # mean of 0 and 0.2
    plans["waypoints"][1] = plans["waypoints"][0]
    assert np.isnan(score(plans)["success_rate_wp_in_wall"])    # no plan in that group


def test_waypoint_report_known_errors_and_straight_line():
    """True waypoints on the straight start-goal line (umaze's free bottom corridor):
    the line's error is 0; samples shifted by (0.4, -0.3) have position error 0.5 and
    squared error 0.16 / 0.09; samples pushed into the wall below are counted."""
    start, goal = np.array([-1.0, -1.0]), np.array([1.0, -1.0])
    times = np.array([0, 40, 80, 127])
    frac = (times[1:-1] / 127.0)[:, None]
    true = np.zeros((1, 2, 4))
    true[0, :, :2] = start + frac * (goal - start)
    cond = np.r_[start, 0.0, 0.0, goal][None]
    samples = np.repeat(true[:, None], 2, axis=1)
    samples[..., 0] += 0.4
    samples[..., 1] -= 0.3
    metrics, err = waypoint_report(UMAZE, samples, true, cond, times)
    mse = (err ** 2).mean(axis=(0, 1))
    assert metrics["line_error"] == pytest.approx(0.0, abs=1e-12)
    assert metrics["pos_error_0"] == pytest.approx(0.5)
    assert metrics["pos_error"] == pytest.approx(0.5)
    np.testing.assert_allclose(mse[:, :2], [[0.16, 0.09]] * 2)
    assert metrics["waypoint_collision_rate"] == 0.0
    assert metrics["segment_collision_rate"] == 0.0 == metrics["data_segment_collision_rate"]
    samples[0, 1, 1, 1] = -1.5                   # the ball 0.1 into the outer wall
    metrics, _ = waypoint_report(UMAZE, samples, true, cond, times)
    assert metrics["waypoint_collision_rate"] == 0.5
    assert metrics["data_waypoint_collision_rate"] == 0.0
    assert metrics["segment_collision_rate"] == 0.5
    # the two samples of waypoint 1 are 0.2 apart: both 0.1 from their mean (a tie, ½),
    # both 0.1 above the two identical samples of waypoint 0 (spread 0)
    assert metrics["spread_in_wall"] == pytest.approx(0.1)
    assert metrics["spread_free"] == pytest.approx(0.1 / 3)
    assert metrics["spread_auc"] == pytest.approx(2.5 / 3)


def test_spread_detection_is_the_pairwise_auc_of_the_samples_spread():
    """The AUC equals the share of (in-wall, free) pairs in which the in-wall waypoint's
    spread is larger (ties ½), counted pair by pair; the spread is the distance to the
    task's mean sample; one sample per task or one group alone gives NaN."""
    rng = np.random.default_rng(0)
    pos = rng.normal(size=(30, 3, 2, 2))
    pos[:, :, 1] *= 2.0                                  # index 1: wider spread
    in_wall = rng.random((30, 3, 2)) < np.array([0.1, 0.4])
    pos[0] = 0.0                                         # three tied spreads of 0
    out = spread_detection(pos, in_wall)
    spread = np.linalg.norm(pos - pos.mean(axis=1, keepdims=True), axis=-1)
    hit, free = spread[in_wall], spread[~in_wall]
    pairs = (hit[:, None] > free[None]) + 0.5 * (hit[:, None] == free[None])
    assert out["spread_auc"] == pytest.approx(pairs.mean())
    assert out["spread_auc"] > 0.5                       # the wider index errs more often
    assert out["spread_in_wall"] == pytest.approx(hit.mean())
    assert out["spread_free"] == pytest.approx(free.mean())
    assert spread_detection(np.ones((4, 2, 1, 2)), np.zeros((4, 2, 1), bool)) == {
        "spread_in_wall": pytest.approx(np.nan, nan_ok=True),
        "spread_free": pytest.approx(np.nan, nan_ok=True),
        "spread_auc": pytest.approx(np.nan, nan_ok=True)}
    assert np.isnan(spread_detection(pos[:, :1], in_wall[:, :1])["spread_auc"])


def test_median_calibration_fits_the_bulk_and_the_mean_square_the_whole():
    """Monte Carlo: errors N(0, σ²) per waypoint and dimension, 20 % of the sets replaced
    by gross errors of ±2 (a waypoint on another route).  The median estimate is σ² times
    (Φ⁻¹(½ + ¼/(1 − ε)) / Φ⁻¹(¾))² = 1.73, whatever the gross errors' size; the mean
    square is σ² (1 − ε) + ε · 4; with no contamination both match σ²."""
    rng = np.random.default_rng(0)
    sigma = np.array([[0.1, 0.1, 0.5, 0.5], [0.2, 0.2, 1.0, 1.0]])       # (n_wp, 4)
    err = rng.normal(size=(20000, 4, 2, 4)) * sigma
    clean = error_calibration(err, np.ones((4, 4)), "clean")
    np.testing.assert_allclose(clean["key_var"][1:-1], sigma ** 2, rtol=0.03)
    np.testing.assert_allclose(clean["median"]["key_var"][1:-1], sigma ** 2, rtol=0.05)
    np.testing.assert_allclose(clean["median"]["perturb_std"], sigma, rtol=0.03)
    gross = rng.random(20000) < 0.2
    err[gross] = rng.choice([-2.0, 2.0], size=err[gross].shape)
    cal = error_calibration(err, np.ones((4, 4)), "contaminated")
    np.testing.assert_allclose(cal["key_var"][1:-1], 0.8 * sigma ** 2 + 0.2 * 4, rtol=0.05)
    factor = (norm.ppf(0.5 + 0.25 / 0.8) / norm.ppf(0.75)) ** 2
    np.testing.assert_allclose(cal["median"]["key_var"][1:-1], factor * sigma ** 2, rtol=0.05)
    assert cal["key_var"][0] == [1.0] * 4 == cal["median"]["key_var"][-1]   # start, goal
    sets = np.asarray(cal["errors"])                      # whole sets, evenly spaced
    assert sets.shape == (512, 2, 4)
    flat = err.reshape(-1, 2, 4).astype(np.float32)
    np.testing.assert_array_equal(sets[[0, -1]], flat[[0, -1]])
    assert 0.1 < (np.abs(sets) == 2.0).all(axis=(1, 2)).mean() < 0.3   # the gross share kept


def test_a_segment_through_the_wall_between_free_waypoints_is_counted():
    """umaze: start and goal in the free top row, one waypoint in the bottom row: both
    waypoints are free, but the segments to and from it cross the middle wall."""
    start, goal = np.array([-1.0, 1.0]), np.array([1.0, 1.0])
    times = np.array([0, 63, 127])
    true = np.array([[[0.0, 1.0, 0.0, 0.0]]])                 # on the free top row
    samples = np.array([[[[0.0, 1.0, 0, 0]], [[0.0, -1.0, 0, 0]]]])   # the second: below
    cond = np.r_[start, 0.0, 0.0, goal][None]
    metrics, _ = waypoint_report(UMAZE, samples, true, cond, times)
    assert metrics["waypoint_collision_rate"] == 0.0              # every waypoint is free
    assert metrics["segment_collision_rate"] == 0.5
    assert metrics["data_segment_collision_rate"] == 0.0


def test_densify_bounds_spacing():
    pts = densify(np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 0.5]]), 0.01)
    assert np.linalg.norm(np.diff(pts, axis=0), axis=-1).max() <= 0.01 + 1e-12
    np.testing.assert_allclose(pts[[0, -1]], [[0.0, 0.0], [1.0, 0.5]])


def test_cost_matches_penetration_and_is_zero_in_free_space():
    pos = np.array([[-1.0, 0.65], [-0.5, 0.55], [0.0, 0.62], [0.5, 0.97]])
    traj = torch.tensor(np.c_[pos, np.zeros_like(pos)])[None]
    mids = 0.5 * (pos[1:] + pos[:-1])
    expected = penetration(UMAZE, np.concatenate([pos, mids])).sum()
    assert collision_cost(UMAZE, traj).item() == pytest.approx(expected)
    free = torch.tensor(np.c_[line((-1.0, 1.0), (1.0, 1.0), 20), np.zeros((20, 2))])[None]
    assert collision_cost(UMAZE, free).item() == 0.0


def test_cost_gradcheck():
    # states and midpoints stay >= 0.005 away from the kinks of relu and of the box distance
    pos = np.array([[-1.0, 0.66], [-0.42, 0.57], [0.3, 0.55], [0.58, 0.35], [0.56, 0.1],
                    [0.61, -0.3]])
    traj = torch.tensor(np.c_[pos, np.zeros_like(pos)], dtype=torch.float64)[None]
    traj.requires_grad_(True)
    assert collision_cost(UMAZE, traj).item() > 0.0
    assert torch.autograd.gradcheck(lambda t: collision_cost(UMAZE, t), (traj,), eps=1e-6,
                                    atol=1e-6)
    grad, = torch.autograd.grad(collision_cost(UMAZE, traj).sum(), traj)
    assert grad[0, 2, 1] < 0                  # above the wall top y = 0.5: descent lifts it


def test_step_penetration_is_each_steps_own_swept_check():
    # a free route, then a detour whose steps clip the corner of umaze's wall (2, 2), then
    # free again; each step's value must be max_penetration of that two-point path, and the
    # long path is cut into chunks without changing a value
    path = np.concatenate([line((-1.0, 1.0), (0.2, 0.9), 40), line((0.9, 0.2), (1.0, -1.0), 40)])
    steps = step_penetration(UMAZE, path, chunk=7)
    dense = max_penetration(UMAZE, np.stack([path[:-1], path[1:]], axis=1))
    assert steps.shape == (len(path) - 1,)
    np.testing.assert_allclose(steps, dense, atol=1e-3)   # both sample within 0.0025 of the path
    assert steps[39] > 0.02 and steps[:39].max() == 0.0 and steps[40:].max() == 0.0
    np.testing.assert_allclose(steps.max(), max_penetration(UMAZE, path[None])[0], atol=1e-3)
