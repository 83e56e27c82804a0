from __future__ import annotations

import numpy as np

from hdiff.tasks.maze2d.metrics import run_closed_loop, score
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
    from hdiff.tasks.maze2d.plotting import plans_figure

    plans["success"][1] = False
    fig = plans_figure(plans, max_plans=4)
    axes = [ax for ax in fig.axes if ax.get_title()]
    assert [ax.get_title() for ax in axes] == ["plan 0: success", "plan 1: failure",
                                              "plan 2: success", "plan 3: success"]
    assert all(ax.get_xlabel() == "x" and ax.get_ylabel() == "y" for ax in axes)
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert {"start", "goal", "wall", "end of a failed plan"} <= set(labels)
    assert any("waypoints" in t for t in labels)
    assert fig._suptitle.get_text().endswith("3 of 4 plans shown succeed")
    rec = rr.RecordingStream("hdiff_maze2d_test")
    rec.save(tmp_path / "plans.rrd")
    task.log_rerun(plans, rec)
    rec.flush()
    assert (tmp_path / "plans.rrd").stat().st_size > 1000
