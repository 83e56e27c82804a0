"""The learning-free reference and hgpmp's start at its prior: gp_mean plans exactly the GP
posterior mean ξ of eq. (8), an untrained hgpmp plans ξ, calibrated K_y replaces the
configured one in both training and planning, and inpainting pins hgpmp's endpoints."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from hdiff.cli import CONF_DIR
from hdiff.gp import GPPrior
from hdiff.pipeline.config import lower_config, upper_config
from hdiff.pipeline.data import load_dataset
from hdiff.planners import UpperPlanner, planner_class
from hdiff.planners.checkpoints import attach_upper
from hdiff.planners.stats import dataset_stats
from hdiff.tasks import get_task

os.environ.setdefault("MLFLOW_DISABLE_TELEMETRY", "true")


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    root = tmp_path_factory.mktemp("prior_ref")

    def cfg_of(method, *over):
        with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
            return compose("train", overrides=[
                "task=maze2d_umaze", "experiment=smoke", f"method={method}",
                f"data_dir={root / 'data'}", *over])

    cfg = cfg_of("hgpmp")
    task = get_task(cfg.task)
    data = load_dataset(task, cfg)
    stats = dataset_stats(task, data, OmegaConf.to_container(cfg.method, resolve=True), n=256)
    stats["dataset_roughness"] = 0.0
    upper = UpperPlanner(upper_config(cfg, stats))
    return {"cfg_of": cfg_of, "task": task, "stats": stats, "upper": upper, "data": data}


def planner(setup, method, *over):
    cfg = setup["cfg_of"](method, *over)
    p = planner_class(method)(lower_config(cfg, setup["stats"]))
    attach_upper(p, setup["upper"])
    return p.eval()


def hand_keys(task, b=3):
    """Start, 8 waypoints on a free corridor of the umaze, goal: (B, 10, 4) world units."""
    cond = task.eval_conditions(b, 0)
    times = task.spec.times
    frac = (times / times[-1])[None, :, None]
    start, goal = cond["starts"][:, None, :2], cond["goals"][:, None]
    values = np.zeros((b, len(times), 4), np.float32)
    values[..., :2] = start + frac * (goal - start)
    values[:, 0] = cond["starts"]
    values[:, -1, 2:] = 0.0
    var = np.broadcast_to(task.spec.key_var(), values.shape).copy()
    return cond, {"key_times": np.broadcast_to(times, (b, len(times))).copy(),
                  "key_values": values, "key_var": var}


def dense_xi(task, stats, keys, var_rows):
    """ξ of eq. (8) in world units, straight from the GP prior (no normaliser)."""
    out = []
    for b in range(len(keys["key_values"])):
        prior = GPPrior.constant_velocity(task.horizon, 2, task.dt, qc=stats["qc"],
                                          start_cov=100.0)
        post = prior.condition(times=keys["key_times"][b], values=keys["key_values"][b],
                               obs_cov=var_rows)
        out.append(np.asarray(post.mean, dtype=np.float64))
    return np.stack(out)


def test_gp_mean_plans_the_gp_posterior_mean_exactly(setup):
    task = setup["task"]
    p = planner(setup, "gp_mean", "method.calibrated_ky=false")
    assert p.denoiser is None and not p.trainable
    cond, keys = hand_keys(task)
    out = p.plan(cond, keys, torch.Generator().manual_seed(0))
    xi = dense_xi(task, setup["stats"], keys, task.spec.key_var())
    np.testing.assert_allclose(out["traj"].numpy(), xi, atol=2e-5)
    assert torch.equal(out["traj"], out["prior_mean"])


def test_untrained_hgpmp_plans_its_prior_mean(setup):
    task = setup["task"]
    cond, keys = hand_keys(task)
    h = planner(setup, "hgpmp", "method.calibrated_ky=false")
    g = planner(setup, "gp_mean", "method.calibrated_ky=false")
    out = h.plan(cond, keys, torch.Generator().manual_seed(3))
    ref = g.plan(cond, keys, torch.Generator().manual_seed(0))["traj"]
    assert (out["traj"] - out["prior_mean"]).abs().max() < 1e-6
    assert (out["traj"] - ref).abs().max() < 1e-6


def test_calibrated_key_variances_replace_the_configured_ones(setup):
    task = setup["task"]
    cond, keys = hand_keys(task)
    cal_var = task.spec.key_var().astype(np.float64)
    cal_var[1:-1] = [0.09, 0.04, 1.0, 2.0]
    setup["upper"].config["calibration"] = {"key_var": cal_var.tolist(),
                                            "perturb_std": np.sqrt(cal_var[1:-1]).tolist()}
    try:
        p = planner(setup, "gp_mean", "ablation=ky_window_mean_square")   # the top-level entry
        got = p.plan(cond, keys, None)["traj"].numpy()
        np.testing.assert_allclose(got, dense_xi(task, setup["stats"], keys, cal_var),
                                   atol=2e-5)
        fixed = planner(setup, "gp_mean", "ablation=fixed_ky").plan(cond, keys, None)
        assert np.abs(fixed["traj"].numpy() - got).max() > 1e-3   # K_y matters here
        var = p.key_variances(torch.as_tensor(keys["key_var"]), p.calibration())
        assert torch.equal(var[0], torch.as_tensor(cal_var))
    finally:
        setup["upper"].config.pop("calibration")


def test_calibration_needs_an_upper_level(setup):
    cfg = setup["cfg_of"]("hgpmp")
    p = planner_class("hgpmp")(lower_config(cfg, setup["stats"]))
    with pytest.raises(ValueError, match="upper level"):
        p.calibration()


def test_perturbation_draws_from_the_calibrated_errors(setup):
    task = setup["task"]
    _, keys = hand_keys(task, b=4000)
    batch = {k: torch.as_tensor(v) for k, v in keys.items()}
    std = np.array([[0.3, 0.1, 2.0, 0.5]] * task.spec.n_waypoints)
    std[2] = [0.01, 0.02, 0.03, 0.04]
    out = task.perturb_keys(batch, torch.Generator().manual_seed(0), {"perturb_std": std})
    d = (out["key_values"] - batch["key_values"]).numpy()
    assert np.all(d[:, [0, -1]] == 0)                      # start and goal untouched
    np.testing.assert_allclose(d[:, 1:-1].std(axis=0), std, rtol=0.06)


def test_mse_term_is_refused_with_eps(setup):
    from hdiff.pipeline.config import validate

    with pytest.raises(ValueError, match="mse_weight"):
        validate(setup["cfg_of"]("hgpmp", "method.prediction=eps", "method.mse_weight=1"))


def test_assess_upper_recovers_a_known_error_scale(setup, monkeypatch):
    """Synthetic upper-level samples = true waypoints + N(0, σ²) per index and dimension:
    the calibration returns σ² and the metrics the matching position error."""
    from hdiff.pipeline import upper_report
    from hdiff.planners.stats import sample_items

    task = setup["task"]
    val = task.dataset(Path(setup["cfg_of"]("hgpmp").data_dir), "val")
    n, s, seed = 400, 1000, 5   # the smoke val split has few windows: many samples each
    items = sample_items(val, n, seed)
    sigma = np.linspace(0.05, 0.4, task.spec.n_waypoints)[:, None] * np.array([1, 2, 5, 3])
    rng = np.random.default_rng(0)

    class FakeUpper:
        def __init__(self):
            self.task = task

        def sample(self, cond, gen, sample_steps=None, eta=1.0):
            true = np.repeat(items["upper_target"], s, axis=0)
            assert np.array_equal(cond, np.repeat(items["upper_cond"], s, axis=0))
            return true + rng.normal(size=true.shape) * sigma

    metrics, cal = upper_report.assess_upper(FakeUpper(), val_dir := Path(
        setup["cfg_of"]("hgpmp").data_dir), n_windows=n, samples_per_window=s, seed=seed)
    assert val_dir.exists()
    var = np.asarray(cal["key_var"])
    np.testing.assert_allclose(var[1:-1], sigma ** 2, rtol=0.1)
    np.testing.assert_allclose(var[[0, -1]], task.spec.key_var()[[0, -1]])
    np.testing.assert_allclose(cal["perturb_std"], sigma, rtol=0.05)
    # E|e| for a 2-D normal with stds (a, 2a): between a·sqrt(pi/2) and 2a·sqrt(pi/2)
    for k in range(task.spec.n_waypoints):
        lo, hi = sigma[k, 0] * np.sqrt(np.pi / 2), sigma[k, 1] * np.sqrt(np.pi / 2)
        assert lo < metrics[f"pos_error_{k}"] < hi
    assert 0.0 <= metrics["waypoint_collision_rate"] <= 1.0


def test_inpainted_hgpmp_starts_at_the_start_and_ends_at_the_goal(setup):
    """``method.inpaint=true`` (ablation inpaint_endpoints) re-imposes the start state and
    the goal position after every reverse step: a network that moves the plan (random
    weights) still starts exactly at the start and ends at the goal; without it the
    plan's endpoints move with the network."""
    task = setup["task"]
    cond, keys = hand_keys(task)
    plans = {}
    for inpaint in (True, False):
        h = planner(setup, "hgpmp", "method.calibrated_ky=false", f"method.inpaint={inpaint}")
        torch.manual_seed(1)
        with torch.no_grad():
            for p in h.ema.module.parameters():
                p.add_(0.3 * torch.randn_like(p))
        plans[inpaint] = h.plan(cond, keys, torch.Generator().manual_seed(2))
    for out in plans.values():   # the network does move the plan off ξ
        assert (out["traj"] - out["prior_mean"]).abs().max() > 0.05
    starts, goals = torch.as_tensor(cond["starts"]), torch.as_tensor(cond["goals"])
    torch.testing.assert_close(plans[True]["traj"][:, 0], starts, atol=1e-5, rtol=0)
    torch.testing.assert_close(plans[True]["traj"][:, -1, :2], goals, atol=1e-5, rtol=0)
    assert (plans[False]["traj"][:, 0] - starts).abs().max() > 1e-3
