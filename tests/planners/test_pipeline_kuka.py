"""KUKA end to end at experiment=smoke: every method trains, plans, is scored on snapped
and raw flags and in the pybullet replay; the upper level's timing calibration; the
single-level baselines see the scene."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest
from mlflow import MlflowClient

from hdiff.pipeline.evaluate import plan_tasks
from hdiff.pipeline.train import run_training
from hdiff.planners import checkpoints
from tests.planners.test_pipeline import METHODS, make_cfg

os.environ.setdefault("MLFLOW_DISABLE_TELEMETRY", "true")


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    return tmp_path_factory.mktemp("pipeline_kuka")


@pytest.fixture(scope="module")
def trained(workdir):
    return {m: run_training(make_cfg(workdir, f"method={m}", "experiment.eval.closed_loop=true",
                                     task="kuka_stack")) for m in METHODS}


@pytest.mark.parametrize("method", METHODS)
def test_every_method_is_scored_geometric_raw_and_executed(workdir, trained, method):
    out = trained[method]
    mlc = MlflowClient(f"sqlite:///{workdir / 'mlflow.db'}")
    metrics = mlc.get_run(out["eval_run_id"]).data.metrics
    for key in ("eval/success_rate", "eval/success_rate_raw", "eval/executed_success_rate",
                "eval/executed_grasp_rate", "eval/key_fallback_rate", "eval/grasp_delay",
                "eval/roughness"):
        assert key in metrics, key
    plans = np.load(Path(out["out_dir"]) / "plans.npz")
    assert plans["executed_success"].shape == (3,) and plans["raw_flags"].shape == (3, 128)
    # the scored flags are the snapped contact phase: one run between bin steps
    for f, tg, tr in zip(plans["flags"], plans["grasp_t"], plans["release_t"], strict=True):
        np.testing.assert_array_equal(np.flatnonzero(f), np.arange(tg, tr))
    if method in ("diffuser_keycond", "hgpmp", "gp_mean"):
        np.testing.assert_array_equal(plans["key_times"][:, 1], plans["grasp_t"])
        np.testing.assert_array_equal(plans["key_times"][:, 2], plans["release_t"])


def test_upper_level_timing_errors_become_the_calibration(workdir, trained):
    mlc = MlflowClient(f"sqlite:///{workdir / 'mlflow.db'}")
    upper = trained["hgpmp"]["upper_run_id"]
    metrics = mlc.get_run(upper).data.metrics
    for key in ("upper/grasp_step_error", "upper/release_step_error", "upper/fallback_rate",
                "upper/grasp_bin_accuracy", "upper/flag_error"):
        assert key in metrics, key
    cal = json.loads(Path(mlc.download_artifacts(upper, "calibration.json", str(workdir)))
                     .read_text())
    probs = np.asarray(cal["shift_probs"])
    assert probs.shape[0] == 2 and probs.shape[1] % 2 == 1
    np.testing.assert_allclose(probs.sum(1), 1.0)
    key_var = np.asarray(cal["key_var"])
    assert key_var.shape == (3, 7) and np.all(key_var[1:] == 1e-6)


def test_single_level_baselines_see_the_block_layout(trained):
    for method in ("diffuser", "edmp"):
        planner = checkpoints.load(Path(trained[method]["model"]))
        assert planner.uses_task_vector()
        task = planner.task
        cond = task.eval_conditions(2)
        moved = {k: v.copy() for k, v in cond.items()}
        moved["upper_cond"][:, 7:35] += 0.1          # the 4 block poses only
        a = plan_tasks(planner, cond, seed=0)["plans"]["joints"]
        b = plan_tasks(planner, moved, seed=0)["plans"]["joints"]
        again = plan_tasks(planner, cond, seed=0)["plans"]["joints"]
        np.testing.assert_array_equal(a, again)
        assert np.abs(a - b).max() > 1e-4, method
        assert not checkpoints.load(Path(trained["hgpmp"]["model"])).uses_task_vector()


def test_projected_residual_is_the_gp_posterior_shape(workdir, trained):
    """τ̂0 − ξ = (I − K₀Hᵀ S⁻¹ H) r, so applied to the columns of K₀ it gives the dense
    posterior covariance of eq. (9) from the GP library; at the keys the residual vanishes."""
    import torch

    planner = checkpoints.load(Path(trained["hgpmp"]["model"]))
    upper = trained["hgpmp"]["upper_run_id"]
    checkpoints.attach_upper(planner, checkpoints.load(workdir / "runs" / upper / "planner.pt"))
    assert planner.residual == "projected"
    task = planner.task
    cond = task.eval_conditions(1)
    keys = task.keys_from_upper(planner.upper.sample(cond["upper_cond"]), cond)
    nk = planner.normalize_keys(keys["key_times"], torch.as_tensor(keys["key_values"]),
                                planner.key_variances(keys["key_var"], planner.calibration()))
    k0 = planner._prior_cov()
    n = k0.shape[0]
    rep = {k: v.expand(n, *v.shape[1:]) for k, v in nk.items()}
    prior = planner.make_prior(rep)
    compose = planner.output_map(prior, rep)
    cols = k0.T.reshape(n, task.horizon, 7)    # float64: K₀ ≫ K, so float32 would cancel
    xi = prior.mean.to(cols)
    shaped = (compose(cols) - xi).reshape(n, n).T                  # (I − P) K₀, column-wise
    post = planner.base_prior.condition(
        nk["times"][0].numpy(), nk["values"][:1].double().numpy(), nk["var"][0].numpy(),
        dims=task.key_dims).positions(planner.keep).dense_covariance()
    scale = post.abs().max()
    assert (shaped - post).abs().max() < 1e-4 * scale
    r = torch.randn(1, task.horizon, 7)
    one = {k: v[:1] for k, v in nk.items()}
    out = planner.output_map(planner.make_prior(one), one)(r) - planner.make_prior(one).mean.float()
    at_keys = out[0, nk["times"][0]]
    assert at_keys.abs().max() < 1e-2 * r.abs().max()
