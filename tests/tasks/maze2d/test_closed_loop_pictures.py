from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
import pytest
from matplotlib.patches import Ellipse

from hdiff.tasks.maze2d.metrics import run_closed_loop, score, success
from hdiff.tasks.maze2d.plotting import plans_figure
from hdiff.tasks.maze2d.windows import window


def test_tracking_a_dataset_episode_reaches_its_goal(small_data):
    task, data_dir = small_data
    episodes = [e for e in task.episodes(data_dir)
                if e.success and 60 < len(e.states) <= task.horizon][:5]
    trajs = np.stack([window(e.states, 0, task.horizon) for e in episodes])
    cond = {"starts": trajs[:, 0], "goals": np.stack([e.goal for e in episodes])}
    plans = task.make_plans(trajs, cond, {})
    result = run_closed_loop(plans)
    assert result["success"].all()
    assert (result["normalized_score"] > 50).all()
    metrics = score(plans, closed_loop=True)
    assert metrics["closed_loop_success_rate"] == 1.0
    assert task.score(plans, closed_loop=True)["normalized_score"] == metrics["normalized_score"]
    assert "normalized_score" not in task.score(plans)                 # eval.closed_loop: false
    assert task.score(plans, data_dir=data_dir)["dataset_roughness"] > 0.0
    np.testing.assert_array_equal(task.trajectory_points(trajs[None]), trajs[None, ..., :2])


def test_plot_and_rerun(small_data, tmp_path):
    import rerun as rr

    task, _ = small_data
    ev = task.eval_conditions(4)
    upper = ev["reference"][:, task.spec.times[1:-1]]
    plans = task.make_plans(ev["reference"], ev, {
        "upper": upper, "waypoint_cov": np.tile(np.diag([0.01, 0.02]), (4, 8, 1, 1))})
    png = task.plot_plans(plans, tmp_path / "plans.png", max_plans=4)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000
    plans["success"][1] = False
    fig = plans_figure(plans, max_plans=4)
    axes = [ax for ax in fig.axes if ax.get_title()]
    assert [ax.get_title() for ax in axes] == ["plan 0: success", "plan 1: failure",
                                              "plan 2: success", "plan 3: success"]
    assert all(ax.get_xlabel() == "x" and ax.get_ylabel() == "y" for ax in axes)
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert {"start", "goal", "wall", "upper-level waypoints"} <= set(labels)
    assert "2σ ellipse of K_y (σ = 0.14)" in labels          # √0.02, drawn at that size
    assert fig._suptitle.get_text().endswith("3 of 4 plans shown succeed")
    rec = rr.RecordingStream("hdiff_maze2d_test")
    rec.save(tmp_path / "plans.rrd")
    task.log_rerun(plans, rec)
    rec.flush()
    assert (tmp_path / "plans.rrd").stat().st_size > 1000


def hand_built_plans(waypoint_var: float | None = None) -> dict[str, np.ndarray]:
    """Three umaze plans of 51 states (its wall block spans x in [-1.5, 0.5], y in
    [-0.5, 0.5]): 0 runs down the free column x = 1 to its goal; 1 runs down x = -1 through
    the wall block to its goal, so the ball (radius 0.1) first enters a wall at y = 0.6;
    2 runs from (1, 1) to (1, 0), free, and ends 2.2 from its goal (-1, -1).  With
    ``waypoint_var`` two waypoints per plan carry that isotropic K_y."""
    line = np.linspace(0.0, 1.0, 51)[:, None]
    ends = np.array([[(1, 1), (1, -1)], [(-1, 1), (-1, -1)], [(1, 1), (1, 0)]], float)
    pos = ends[:, :1] + line[None] * (ends[:, 1:] - ends[:, :1])
    plans = {"positions": pos, "velocities": np.zeros_like(pos),
             "starts": np.concatenate([ends[:, 0], np.zeros((3, 2))], 1),
             "goals": np.array([(1, -1), (-1, -1), (-1, -1)], float), "maze": np.array("umaze")}
    if waypoint_var is not None:
        plans["waypoints"] = np.concatenate([pos[:, [17, 34]], np.zeros((3, 2, 2))], -1)
        plans["waypoint_cov"] = np.full((3, 2, 2), waypoint_var)
    plans["success"] = success(plans)
    return plans


def markers(ax, marker: str) -> list[np.ndarray]:
    """(x, y) of every line of ``ax`` drawn with ``marker``."""
    return [np.ravel(line.get_xydata()) for line in ax.get_lines() if line.get_marker() == marker]


def legend_labels(fig) -> list[str]:
    return [t.get_text() for t in fig.legends[0].get_texts()]


def test_failed_plans_show_their_first_wall_crossing_or_their_missed_end():
    plans = hand_built_plans()
    np.testing.assert_array_equal(plans["success"], [True, False, False])
    fig = plans_figure(plans)
    ok, wall, short = fig.axes[:3]
    assert markers(ok, "X") == [] and markers(ok, "s") == []
    (hit,) = markers(wall, "X")
    np.testing.assert_allclose(hit, [-1.0, 0.6], atol=0.006)   # densified every 0.005
    assert markers(wall, "s") == []                             # it ends on its goal
    assert markers(short, "X") == []
    np.testing.assert_allclose(markers(short, "s"), [[1.0, 0.0]])
    labels = legend_labels(fig)
    assert labels == ["start", "goal", "plan (dark → light: time)", "wall",
                      "first wall crossing", "end of a plan that misses the goal"]
    plt.close(fig)


def test_the_legend_names_only_what_is_drawn():
    plans = hand_built_plans()
    fig = plans_figure(plans, max_plans=1)                      # the successful plan alone
    assert legend_labels(fig) == ["start", "goal", "plan (dark → light: time)", "wall"]
    plt.close(fig)


@pytest.mark.parametrize("var, n_ellipses, label", [
    (0.01, 6, "2σ ellipse of K_y (σ = 0.1)"),
    (1e-6, 0, "upper-level waypoints (K_y σ = 0.001: 2σ under the marker, not drawn)")])
def test_waypoint_ellipses_are_drawn_only_where_visible_and_the_legend_says_so(
        var, n_ellipses, label):
    fig = plans_figure(hand_built_plans(waypoint_var=var))
    ellipses = [p for ax in fig.axes for p in ax.patches if isinstance(p, Ellipse)]
    assert len(ellipses) == n_ellipses
    assert all(np.isclose(e.width, 4 * np.sqrt(var)) for e in ellipses)
    assert sum(len(markers(ax, "x")) for ax in fig.axes) == 3   # one x line of 2 per plan
    labels = legend_labels(fig)
    assert label in labels
    assert any(t.startswith("2σ ellipse") for t in labels) == (n_ellipses > 0)
    plt.close(fig)
