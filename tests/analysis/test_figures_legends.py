"""The qualitative figures name what they draw: legends, start and goal markers, steps."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
import pytest
from matplotlib.colors import to_rgba

import analysis.qualitative as qualitative
from hdiff.tasks.kuka.kinematics import ee_position_np
from tests.analysis.conftest import CHAIN, kuka_plans, maze_plans


@pytest.fixture
def figures(monkeypatch) -> list:
    """The figures the functions would save, kept open instead of written."""
    kept: list = []
    monkeypatch.setattr(qualitative, "save_figure", lambda fig, stem: kept.append(fig) or [])
    yield kept
    for fig in kept:
        plt.close(fig)


def legend_labels(fig) -> list[str]:
    (legend,) = fig.legends
    return [t.get_text() for t in legend.get_texts()]


def marker_points(ax, marker: str) -> np.ndarray:
    """(n, d) data points of the lines of ``ax`` drawn with ``marker`` (2-D or 3-D)."""
    pts = []
    for line in ax.get_lines():
        if line.get_marker() == marker:
            data = line.get_data_3d() if hasattr(line, "get_data_3d") else line.get_data()
            pts.append(np.ravel(data))
    return np.array(pts)


def scatter_points(ax, color: str) -> np.ndarray:
    """(n, 3) points of the black-edged 3-D scatters of ``ax`` filled with ``color`` (the
    blocks have no edge)."""
    rgba = [to_rgba(color)], [to_rgba("k")]
    return np.array([np.ravel(c._offsets3d) for c in ax.collections
                     if np.allclose(c.get_facecolor(), rgba[0])
                     and np.allclose(c.get_edgecolor(), rgba[1])])


def crossing_maze_plans() -> dict[str, np.ndarray]:
    """The synthetic umaze plans with plan 1 replaced by one that runs from (-1, 1) down
    through the wall block to its goal (-1, -1): the ball first touches it at y = 0.6."""
    plans = maze_plans(0.1)
    plans["positions"][1] = np.linspace((-1.0, 1.0), (-1.0, -1.0), 16)
    plans["goals"][1] = (-1.0, -1.0)
    return plans


def test_maze_samples_have_start_goal_failure_markers_and_a_legend_of_them(figures):
    plain = crossing_maze_plans()
    hier = maze_plans(0.2)
    hier["waypoints"] = np.concatenate([hier["positions"][:, [5, 10]], np.zeros((3, 2, 2))], -1)
    qualitative.maze_samples_figure({"diffuser": plain, "hgpmp": hier}, "unused", n_plans=3)
    (fig,) = figures
    assert legend_labels(fig) == ["start", "goal", "plan (dark → light: time)", "wall",
                                  "upper-level waypoints", "first wall crossing"]
    axes = np.array(fig.axes).reshape(2, 3)
    for row, plans in enumerate((plain, hier)):
        for b in range(3):
            np.testing.assert_allclose(marker_points(axes[row, b], "o"), [plans["starts"][b, :2]])
            np.testing.assert_allclose(marker_points(axes[row, b], "*"), [plans["goals"][b]])
    np.testing.assert_allclose(marker_points(axes[0, 1], "X"), [[-1.0, 0.6]], atol=0.006)
    assert all(len(marker_points(ax, "X")) == 0 for ax in np.delete(axes.ravel(), 1))
    assert len(marker_points(axes[0, 0], "x")) == 0 and len(marker_points(axes[1, 0], "x")) == 1


def test_maze_samples_without_waypoints_or_failures_leave_them_out_of_the_legend(figures):
    plans = maze_plans(0.1)
    qualitative.maze_samples_figure({"diffuser": plans}, "unused", n_plans=1)
    assert legend_labels(figures[0]) == ["start", "goal", "plan (dark → light: time)", "wall"]


def test_kuka_samples_mark_start_grasp_and_goal_and_name_them(figures):
    plans = kuka_plans()
    qualitative.kuka_samples_figure({"diffuser": plans}, "unused", n_plans=2)
    (fig,) = figures
    assert legend_labels(fig) == ["arm at t=0", "tool path", "start (tool at t=0)",
                                  "grasp point", "goal: place point", "grasp block",
                                  "release block", "other blocks"]
    start = ee_position_np(plans["joints"][:, 0].astype(np.float64))
    for b, ax in enumerate(fig.axes[:2]):
        tool = [line for line in ax.get_lines() if line.get_color() == "tab:cyan"]
        assert len(tool) == 1
        np.testing.assert_allclose(scatter_points(ax, "tab:green"), [start[b]])
        np.testing.assert_allclose(scatter_points(ax, "tab:purple"), [plans["grasp_point"][b]])
        np.testing.assert_allclose(scatter_points(ax, "tab:red"), [plans["place_point"][b]])


def test_denoising_panels_name_their_step_and_colour_each_task(figures):
    plans = maze_plans(0.1)
    qualitative.denoising_figure({"hgpmp": (np.arange(5), CHAIN)}, "unused", maze_name="umaze",
                                 plans_by_method={"hgpmp": plans})
    (fig,) = figures
    assert [ax.get_title() for ax in fig.axes] == [
        "Hierarchical GPMP: 0/4 reverse steps (prior sample)",
        "Hierarchical GPMP: 1/4 reverse steps", "Hierarchical GPMP: 2/4 reverse steps",
        "Hierarchical GPMP: 3/4 reverse steps", "Hierarchical GPMP: 4/4 reverse steps (plan)"]
    assert legend_labels(fig) == ["wall", "task 0", "task 1", "start (o, task colour)",
                                  "goal (*, task colour)"]
    for ax in fig.axes:
        lines = [line for line in ax.get_lines() if line.get_marker() == "None"]
        assert [line.get_color() for line in lines] == ["C0", "C1"]
        np.testing.assert_allclose(marker_points(ax, "o"), plans["starts"][:2, :2])
        np.testing.assert_allclose(marker_points(ax, "*"), plans["goals"][:2])
        assert [line.get_color() for line in ax.get_lines() if line.get_marker() == "o"] \
            == ["C0", "C1"]


def test_denoising_without_plans_draws_and_names_no_start_or_goal(figures):
    qualitative.denoising_figure({"hgpmp": (np.arange(5), CHAIN)}, "unused", maze_name="umaze")
    (fig,) = figures
    assert legend_labels(fig) == ["wall", "task 0", "task 1"]
    assert all(len(marker_points(ax, "o")) == 0 for ax in fig.axes)


def test_kuka_denoising_marks_tool_start_and_place_point_in_3d(figures):
    plans = kuka_plans()
    ee = ee_position_np(plans["joints"].astype(np.float64))
    chain = np.stack([ee * s / 2 for s in range(3)])
    qualitative.denoising_figure({"diffuser": (np.arange(3), chain)}, "unused",
                                 plans_by_method={"diffuser": plans})
    (fig,) = figures
    assert legend_labels(fig) == ["task 0", "task 1", "start (o, task colour)",
                                  "goal (*, task colour)"]
    for ax in fig.axes:
        np.testing.assert_allclose(marker_points(ax, "o"), ee[:, 0])
        np.testing.assert_allclose(marker_points(ax, "*"), plans["place_point"])
