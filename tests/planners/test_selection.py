"""``planner.select_n``: the best of N candidates under the task's exact check, for the
hierarchical planners by ξ (no lower-level call) and for the others among full plans; a
selection evaluation is its own run and its own table row."""

from __future__ import annotations

import numpy as np
import pytest
from mlflow import MlflowClient
from omegaconf import OmegaConf

from analysis.runs import jobs_from_runs
from hdiff.pipeline.evaluate import plan_tasks
from hdiff.pipeline.evaluate_run import load_with_upper
from hdiff.pipeline.selection import best, check_select_n, repeat, take
from hdiff.pipeline.train import run_training
from tests.planners.test_pipeline import make_cfg


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    return tmp_path_factory.mktemp("selection")


@pytest.fixture(scope="module")
def trained(workdir):
    return {m: run_training(make_cfg(workdir, f"method={m}")) for m in ("diffuser", "gp_mean")}


def load(trained, method):
    cfg = OmegaConf.create({"runs_dir": "runs", "tracking_uri": None, "upper_run": None})
    return load_with_upper(trained[method]["model"], cfg).eval()


def test_best_takes_the_cheapest_candidate_per_task_and_the_first_of_a_tie():
    costs = np.array([3.0, 1.0, 2.0,   0.0, 0.0, 5.0])   # task 0: j=1; task 1: tie → j=0
    pick, per_task = best(costs, 3)
    assert pick.tolist() == [1, 3] and per_task.shape == (2, 3)
    cond = {"upper_cond": np.arange(4.0).reshape(2, 2), "shared": np.array(7.0)}
    rep = repeat(cond, 3)
    assert rep["upper_cond"][:, 0].tolist() == [0, 0, 0, 2, 2, 2] and rep["shared"] == 7.0
    assert take(rep, pick, 6)["upper_cond"][:, 0].tolist() == [0, 2]
    assert check_select_n(None) == 1 and check_select_n(4) == 4
    for bad in (0, -2, 2.5, True, "8"):
        with pytest.raises(ValueError, match="planner.select_n must be an integer"):
            check_select_n(bad)


class TwoCandidates:
    """An upper level whose candidate 0 of every task is the straight line from start to
    goal and candidate 1 the shortest free-cell path (graph keys)."""

    def __init__(self, task, calibration):
        self.task, self.diffusion, self.calibration = task, None, calibration

    def to(self, _device):
        return self

    def sample(self, upper_cond, generator=None, sample_steps=None, eta=1.0):
        cond = np.asarray(upper_cond, np.float64)
        graph = self.task.rule_keys("graph", cond)
        times = self.task.spec.times
        frac = (times[1:-1] / times[-1])[None, :, None]
        line = graph.copy()
        line[..., :2] = cond[:, None, :2] + frac * (cond[:, None, 4:6] - cond[:, None, :2])
        line[..., 2:] = (cond[:, None, 4:6] - cond[:, None, :2]) / (times[-1] * self.task.dt)
        return np.where((np.arange(len(cond)) % 2 == 0)[:, None, None], line, graph
                        ).astype(np.float32)


def test_hierarchical_selection_keeps_the_key_set_whose_xi_is_cheapest(trained):
    """gp_mean plans ξ itself, so each candidate's plan can be computed alone: the selected
    plan is the cheaper one under the scorer's wall check, the lower level runs once per
    task, and selection succeeds at least as often as either candidate alone."""
    planner = load(trained, "gp_mean")
    task = planner.task
    object.__setattr__(planner, "upper", TwoCandidates(task, planner.upper.calibration))
    cond = task.eval_conditions(40, int(task.cfg.eval.seed))
    picked = plan_tasks(planner, cond, select_n=2)
    assert picked["upper_samples"] == 2 and picked["lower_samples"] == 1
    both = plan_tasks(planner, repeat(cond, 2))              # every candidate planned alone
    cost = task.selection_cost(both["plans"]["positions"], repeat(cond, 2)).reshape(-1, 2)
    np.testing.assert_allclose(picked["plans"]["selection_cost"], cost, atol=1e-6)
    chosen = cost.argmin(axis=1)
    expect = both["plans"]["positions"].reshape(40, 2, *both["plans"]["positions"].shape[1:])
    np.testing.assert_allclose(picked["plans"]["positions"], expect[np.arange(40), chosen],
                               atol=1e-5)
    alone = both["plans"]["success"].reshape(40, 2).mean(axis=0)
    assert picked["plans"]["success"].mean() >= alone.max()
    assert (cost[:, 0] > 0).any(), "the test needs tasks whose straight line hits a wall"


def test_single_level_selection_keeps_the_cheapest_of_n_full_plans(trained):
    """Diffuser draws N full plans per task (the same draws as a batch of B·N plans with
    the same seed) and keeps the one the scorer's wall check charges least."""
    planner = load(trained, "diffuser")
    task = planner.task
    cond = task.eval_conditions(6, int(task.cfg.eval.seed))
    picked = plan_tasks(planner, cond, seed=3, select_n=3)
    assert picked["upper_samples"] == 0 and picked["lower_samples"] == 3
    every = plan_tasks(planner, repeat(cond, 3), seed=3)
    pos = every["plans"]["positions"]
    cost = task.selection_cost(pos, repeat(cond, 3)).reshape(6, 3)
    np.testing.assert_allclose(picked["plans"]["selection_cost"], cost, atol=1e-6)
    np.testing.assert_allclose(picked["plans"]["positions"],
                               pos.reshape(6, 3, *pos.shape[1:])[np.arange(6), cost.argmin(1)],
                               atol=1e-5)


def test_selection_evaluation_is_its_own_run_and_row(workdir, trained):
    """hdiff-train with planner.select_n on a finished run evaluates it again as kind
    ``selection``, named by the training run's ``hdiff.selection_run.<N>``; the plain
    row keeps its final evaluation and the selection row is ``<method>+select<N>``."""
    out = run_training(make_cfg(workdir, "method=gp_mean", "resume=true", "planner.select_n=4"))
    mlc = MlflowClient(f"sqlite:///{workdir / 'mlflow.db'}")
    train_id = trained["gp_mean"]["train_run_id"]
    assert out["train_run_id"] == train_id
    tags = mlc.get_run(train_id).data.tags
    sel = mlc.get_run(tags["hdiff.selection_run.4"])
    assert sel.data.tags["hdiff.eval_kind"] == "selection"
    assert sel.data.tags["hdiff.select_n"] == "4"
    assert sel.info.run_name.endswith("/selection select_n=4")
    assert tags["hdiff.eval_run"] != sel.info.run_id
    assert mlc.get_run(tags["hdiff.eval_run"]).data.tags["hdiff.eval_kind"] == "final"
    runs = mlc.search_runs([mlc.get_experiment_by_name("hdiff").experiment_id])
    jobs = {(j.method, j.eval_run_id) for j in jobs_from_runs(runs)}
    assert ("gp_mean+select4", sel.info.run_id) in jobs
    assert ("gp_mean", tags["hdiff.eval_run"]) in jobs
    again = run_training(make_cfg(workdir, "method=gp_mean", "resume=true", "planner.select_n=4"))
    assert again["train_run_id"] == train_id and "eval_run_id" not in again   # done: skipped
