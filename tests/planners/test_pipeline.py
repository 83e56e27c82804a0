"""End to end at experiment=smoke: every planner trains, plans and lands in a real sqlite
MLflow store with its metrics and artifacts; resume, equivalences and config errors."""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_dir
from mlflow import MlflowClient

from hdiff.cli import CONF_DIR
from hdiff.pipeline.train import run_training
from hdiff.planners import PLANNERS, planner_class
from hdiff.planners.stats import sample_items
from hdiff.tracking import rrd_entities

os.environ.setdefault("MLFLOW_DISABLE_TELEMETRY", "true")
METHODS = ["diffuser", "diffuser_keycond", "edmp", "hgpmp", "gp_mean"]


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    root = tmp_path_factory.mktemp("pipeline")
    return root


def make_cfg(workdir: Path, *overrides: str, task: str = "maze2d_umaze"):
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return compose("train", overrides=[
            f"task={task}", "experiment=smoke", f"data_dir={workdir / 'data'}",
            f"tracking_uri=sqlite:///{workdir / 'mlflow.db'}", f"runs_dir={workdir / 'runs'}",
            "progress_bar=false", *overrides])


@pytest.fixture(scope="module")
def trained(workdir):
    """All five methods trained once on the same smoke dataset and store."""
    return {m: run_training(make_cfg(workdir, f"method={m}")) for m in METHODS}


def test_registry_holds_the_five_methods():
    assert set(METHODS) <= set(PLANNERS)
    with pytest.raises(ValueError, match="unknown method"):
        planner_class("nope")


@pytest.mark.parametrize("method", METHODS)
def test_method_trains_plans_and_is_tracked(workdir, trained, method):
    out = trained[method]
    mlc = MlflowClient(f"sqlite:///{workdir / 'mlflow.db'}")
    train_run = mlc.get_run(out["train_run_id"])
    assert train_run.info.status == "FINISHED"
    assert train_run.data.tags["hdiff.method"] == method
    assert train_run.data.tags["hdiff.eval_run"] == out["eval_run_id"]
    steps = [m.step for m in mlc.get_metric_history(out["train_run_id"], "train/loss")]
    curve = mlc.get_metric_history(out["train_run_id"], "eval/success_rate")
    if method == "gp_mean":       # learning-free: nothing trained, nothing logged per step
        assert not steps and not curve
    elif method == "edmp":        # Diffuser's identical network, reused (pipeline/reuse.py)
        assert train_run.data.tags["hdiff.weights_of"] == trained["diffuser"]["train_run_id"]
        assert not steps
    else:
        assert steps and max(steps) <= 6 and len(steps) == len(set(steps))
        assert {m.step for m in curve} >= {3, 6}
    ev = mlc.get_run(out["eval_run_id"])
    assert ev.data.tags["mlflow.parentRunId"] == out["train_run_id"]
    for key in ("eval/success_rate", "eval/roughness", "eval/dataset_roughness",
                "eval/velocity_mae", "eval/plan_seconds"):
        assert key in ev.data.metrics, key
    assert 0.0 <= ev.data.metrics["eval/success_rate"] <= 1.0
    names = {a.path for a in mlc.list_artifacts(out["eval_run_id"])}
    assert {"plans.npz", "plans.png", "rollouts.rrd"} <= names
    plans = np.load(Path(out["out_dir"]) / "plans.npz")
    assert plans["positions"].shape == (3, 128, 2) and plans["velocities"].shape == (3, 128, 2)
    assert np.abs(plans["positions"]).max() < 3.0  # world units, inside the umaze
    entities = rrd_entities(Path(out["out_dir"]) / "rollouts.rrd")
    assert any(e.startswith("/denoising") for e in entities)
    assert any(e.startswith("/plans") for e in entities)
    if method in ("diffuser_keycond", "hgpmp", "gp_mean"):
        assert out["upper_run_id"] is not None
        for key in ("eval/waypoint_collision_rate", "eval/success_rate_wp_free",
                    "eval/start_error"):
            assert key in ev.data.metrics, key
    if method in ("hgpmp", "gp_mean"):
        assert plans["prior_positions"].shape == (3, 128, 2)
        assert "eval/plan_prior_rms" in ev.data.metrics


def test_upper_run_logs_its_held_out_errors_and_calibration(workdir, trained):
    import json

    mlc = MlflowClient(f"sqlite:///{workdir / 'mlflow.db'}")
    upper = trained["hgpmp"]["upper_run_id"]
    metrics = mlc.get_run(upper).data.metrics
    for key in ("upper/waypoint_collision_rate", "upper/pos_error", "upper/line_error",
                "upper/pos_error_0", "upper/line_error_7", "upper/data_waypoint_collision_rate"):
        assert key in metrics, key
    local = mlc.download_artifacts(upper, "calibration.json", str(workdir))
    cal = json.loads(Path(local).read_text())
    from hdiff.planners import checkpoints

    model = checkpoints.load(Path(workdir / "runs" / upper / "planner.pt"))
    assert model.calibration["key_var"] == cal["key_var"]
    assert np.asarray(cal["key_var"]).shape == (10, 4)


def test_upper_level_is_shared_between_keycond_hgpmp_and_gp_mean(trained):
    assert (trained["diffuser_keycond"]["upper_run_id"] == trained["hgpmp"]["upper_run_id"]
            == trained["gp_mean"]["upper_run_id"])


@pytest.fixture(scope="module")
def longer_upper(workdir, trained):
    """hgpmp again, its upper level trained for 5 steps instead of 4."""
    return run_training(make_cfg(workdir, "method=hgpmp", "resume=true",
                                 "experiment.upper.steps=5"))


def test_other_upper_steps_train_a_new_upper_and_a_new_hierarchical_run(
        workdir, trained, longer_upper):
    again = run_training(make_cfg(workdir, "method=hgpmp", "resume=true"))
    assert again["train_run_id"] == trained["hgpmp"]["train_run_id"]  # same config: reused
    assert longer_upper["upper_run_id"] != trained["hgpmp"]["upper_run_id"]
    assert longer_upper["train_run_id"] != trained["hgpmp"]["train_run_id"]
    mlc = MlflowClient(f"sqlite:///{workdir / 'mlflow.db'}")
    steps = [m.step for m in mlc.get_metric_history(longer_upper["upper_run_id"],
                                                    "upper/loss")]
    assert max(steps) == 4  # 5 steps, logged 0..4


def test_eval_with_another_upper_level_is_a_run_of_its_own(workdir, trained, longer_upper):
    from hdiff.pipeline.evaluate_run import load_with_upper, run_evaluation
    from hdiff.planners import checkpoints

    lower, upper = trained["hgpmp"]["train_run_id"], longer_upper["upper_run_id"]
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose("eval", overrides=[
            f"run={lower}", f"upper_run={upper}", "experiment=smoke", "n_tasks=3",
            "closed_loop=false", f"tracking_uri=sqlite:///{workdir / 'mlflow.db'}",
            f"runs_dir={workdir / 'runs'}", "planner.sample_steps=2",
            "planner.upper_steps=3"])
    out = run_evaluation(cfg)
    mlc = MlflowClient(f"sqlite:///{workdir / 'mlflow.db'}")
    tags = mlc.get_run(out["eval_run_id"]).data.tags
    assert tags["hdiff.lower_run"] == lower and tags["hdiff.upper_run"] == upper
    assert tags["hdiff.sample_steps"] == "2" and tags["hdiff.upper_steps"] == "3"
    assert "mlflow.parentRunId" not in tags
    assert mlc.get_run(lower).data.tags["hdiff.eval_run"] == trained["hgpmp"]["eval_run_id"]
    used = load_with_upper(lower, cfg).upper.state_dict()
    for ref, same in ((longer_upper, True), (trained["hgpmp"], False)):
        weights = checkpoints.load(Path(workdir / "runs" / ref["upper_run_id"] / "planner.pt"))
        assert all(torch.equal(v, weights.state_dict()[k]) for k, v in used.items()) == same
    cfg.planner.sample_steps = cfg.planner.upper_steps = None
    cfg.run = trained["diffuser"]["train_run_id"]
    with pytest.raises(ValueError, match="has no upper level"):
        run_evaluation(cfg)
    cfg.run, cfg.upper_run = upper, None
    with pytest.raises(ValueError, match="is an upper-level model.*upper_run="):
        run_evaluation(cfg)
    cfg.run, cfg.n_tasks = lower, 0
    with pytest.raises(ValueError, match="n_tasks must be >= 1"):
        run_evaluation(cfg)


def test_graph_keys_replace_the_upper_level_in_training_and_evaluation(workdir, trained):
    """``upper_run=graph``: no upper level is trained, K_y is calibrated from the rule's
    measured errors, the model file carries it, and its rows are their own."""
    from analysis.runs import method_of
    from hdiff.pipeline.evaluate_run import load_with_upper
    from hdiff.planners import checkpoints
    from hdiff.planners.rule_upper import RuleUpper

    out = run_training(make_cfg(workdir, "method=gp_mean", "upper_run=graph"))
    mlc = MlflowClient(f"sqlite:///{workdir / 'mlflow.db'}")
    tags = mlc.get_run(out["train_run_id"]).data.tags
    assert tags["hdiff.upper_run"] == "graph" and tags["hdiff.keys"] == "graph"
    assert method_of(tags) == "gp_mean+graph" and out["upper_run_id"] == "graph"
    ref = checkpoints.read(Path(out["model"]))["upper"]
    assert ref["run_id"] == "graph" and ref["model"] == ""
    key_var = np.asarray(ref["calibration"]["key_var"])
    assert key_var.shape[-1] == 4 and np.all(key_var[1:-1] > 0)        # measured, per waypoint
    assert out["train_run_id"] != trained["gp_mean"]["train_run_id"]    # not the learned keys'
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose("eval", overrides=[
            f"run={out['train_run_id']}", "experiment=smoke", f"data_dir={workdir / 'data'}",
            f"tracking_uri=sqlite:///{workdir / 'mlflow.db'}", f"runs_dir={workdir / 'runs'}"])
    planner = load_with_upper(out["train_run_id"], cfg)
    assert isinstance(planner.upper, RuleUpper)
    assert planner.upper.calibration == ref["calibration"]             # the trained-with K_y
    cfg.run, cfg.upper_run = trained["hgpmp"]["train_run_id"], "graph"   # re-paired: measured now
    assert load_with_upper(cfg.run, cfg).upper.calibration["key_var"] == ref["calibration"][
        "key_var"]


def test_resume_continues_the_step_count(workdir):
    import lightning as L

    class Interrupt(L.Callback):
        def on_train_batch_end(self, trainer, *_args):
            if trainer.global_step == 4:
                raise KeyboardInterrupt

    from hdiff.pipeline import train as train_mod

    cfg = make_cfg(workdir, "method=diffuser", "seed=7", "experiment.eval.final_tasks=0")
    original = train_mod._progress
    train_mod._progress = lambda _cfg: False
    real_fit = L.Trainer.fit

    def fit_with_interrupt(self, *args, **kwargs):
        self.callbacks.append(Interrupt())
        return real_fit(self, *args, **kwargs)

    L.Trainer.fit = fit_with_interrupt
    try:
        with pytest.raises(KeyboardInterrupt):
            run_training(cfg)
    finally:
        L.Trainer.fit = real_fit
        train_mod._progress = original
    mlc = MlflowClient(f"sqlite:///{workdir / 'mlflow.db'}")
    (stopped,) = mlc.search_runs([mlc.get_experiment_by_name("hdiff").experiment_id],
                                 filter_string="tags.`hdiff.seed` = '7' and "
                                               "tags.`hdiff.role` = 'lower'")
    assert stopped.info.status == "KILLED"                   # resumable, not FAILED
    out = run_training(make_cfg(workdir, "method=diffuser", "seed=7", "resume=true",
                                "experiment.eval.final_tasks=0"))
    run = mlc.get_run(out["train_run_id"])
    assert run.info.run_id == stopped.info.run_id
    assert run.info.status == "FINISHED"
    steps = [m.step for m in mlc.get_metric_history(out["train_run_id"], "train/loss")]
    assert len(steps) == len(set(steps)) and max(steps) == 5  # steps 0..5 of 6, once each
    ckpt = torch.load(Path(workdir / "runs" / out["train_run_id"] / "checkpoints" / "last.ckpt"),
                      weights_only=False, map_location="cpu")
    assert ckpt["global_step"] == 6


def test_hgpmp_without_structure_is_the_isotropic_ddpm(workdir, trained):
    from omegaconf import OmegaConf

    from hdiff.pipeline.config import lower_config
    from hdiff.planners.stats import dataset_stats
    from hdiff.tasks import get_task

    cfg_h = make_cfg(workdir, "method=hgpmp", "method.prediction=x0",
                     "method.structured_noise=false", "method.key_cond=false",
                     "method.perturb=false", "method.calibrated_ky=false",
                     "method.mse_weight=0")
    cfg_d = make_cfg(workdir, "method=diffuser", "method.inpaint=false")
    task = get_task(cfg_h.task)
    data = task.dataset(Path(cfg_h.data_dir))
    stats = dataset_stats(task, data, OmegaConf.to_container(cfg_h.method), n=64)
    stats["dataset_roughness"] = 0.0
    h = planner_class("hgpmp")(lower_config(cfg_h, stats))
    d = planner_class("diffuser")(lower_config(cfg_d, stats))
    d.denoiser.load_state_dict(h.denoiser.state_dict())
    batch = {k: torch.as_tensor(v) for k, v in sample_items(data, 8, 0).items()}
    torch.manual_seed(0)
    loss_h = h.training_step(batch, 0)
    torch.manual_seed(0)
    loss_d = d.training_step(batch, 0)
    assert torch.allclose(loss_h, loss_d)
    cond = task.eval_conditions(2, 0)
    keys = {"key_times": np.zeros((2, 1), np.int64), "key_values": np.zeros((2, 1, 4)),
            "key_var": np.ones((2, 1, 4))}
    d.ema.module.load_state_dict(h.ema.module.state_dict())
    plan_h = h.plan(cond, keys, torch.Generator().manual_seed(1))["traj"]
    plan_d = d.plan(cond, None, torch.Generator().manual_seed(1))["traj"]
    assert torch.allclose(plan_h, plan_d)


@pytest.mark.parametrize(("overrides", "match"), [
    (["task.horizon=130"], "divisible"),
    (["method=hgpmp", "method.ky_scale=-1"], "ky_scale"),
    (["method=hgpmp", "method.ky_estimator=mean"], "ky_estimator"),
    (["method=hgpmp", "method.gp.qc=-2"], "qc"),
    (["method=hgpmp", "task.key_var.waypoint_pos_var=-0.1"], "K_y"),
    (["experiment.eval.final_tasks=-2"], "experiment.eval.final_tasks"),
    (["experiment.eval.n_tasks=0"], "experiment.eval.n_tasks"),
])
def test_bad_config_fails_before_training(workdir, overrides, match):
    with pytest.raises(ValueError, match=match):
        run_training(make_cfg(workdir, *overrides))


def test_unknown_method_or_task_is_a_clear_error(workdir):
    from hydra.errors import MissingConfigException

    with pytest.raises(MissingConfigException, match="method"):
        make_cfg(workdir, "method=nope")
    with pytest.raises(MissingConfigException, match="task"):
        make_cfg(workdir, task="nope")


def test_checkpoint_of_another_task_is_refused(trained):
    from hdiff.planners import checkpoints

    with pytest.raises(ValueError, match="trained on task"):
        checkpoints.load(Path(trained["diffuser"]["model"]), expect_task="kuka_stack")


def run_bench(name: str, *args: str) -> None:
    """``benchmarks/<name>.py`` in this process, with ``args`` as its command line."""
    import runpy
    import sys

    from hdiff.cli.bench import BENCH_DIR

    old = sys.argv
    sys.argv = [str(BENCH_DIR / f"{name}.py"), *args]
    try:
        runpy.run_path(sys.argv[0], run_name="__main__")
    finally:
        sys.argv = old


def test_bench_sampling_runs_every_method_at_few_calls(workdir, trained, tmp_path):
    import csv

    argv = ["sampling", "--experiment", "hdiff", "--task", "maze2d_umaze", "--seed", "0",
            "--data-dir", str(workdir / "data"), "--upper-windows", "8",
            "--scale", "smoke", "--tracking-uri", f"sqlite:///{workdir / 'mlflow.db'}",
            "--runs-dir", str(workdir / "runs"), "--calls", "full", "2", "1",
            "--n-tasks", "2", "--latency-repeats", "1", "--truncate", "2",
            "--upper-calls", "full", "2", "--select-n", "1", "3", "--out", str(tmp_path)]
    run_bench("sampling", *argv[1:])
    with (tmp_path / "sampling.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    got = {(r["method"], r["calls"]) for r in rows}
    for method in ("diffuser", "diffuser_keycond", "edmp", "hgpmp"):
        assert {(method, "4"), (method, "2"), (method, "1")} <= got   # smoke: 4 steps
    assert ("gp_mean", "0") in got
    truncated = {(r["calls"], r["upper_calls"]) for r in rows
                 if r["sampler"] == "ddim from i0=2"}
    assert truncated == {("2", "full"), ("1", "full"), ("2", "2"), ("1", "2")}  # k <= i0
    uppers = {(r["method"], r["upper_calls"]) for r in rows}
    assert {("hgpmp", "full"), ("hgpmp", "2"), ("gp_mean", "2"), ("diffuser", "-")} <= uppers
    assert ("diffuser", "2") not in uppers            # no upper level to sample
    prior_rms = {r["method"]: r["prior_rms"] for r in rows}
    assert float(prior_rms["hgpmp"]) >= 0 and float(prior_rms["gp_mean"]) == 0.0
    assert prior_rms["diffuser"] == ""                # no GP mean to compare with
    ref = next(r for r in rows if r["method"] == "diffuser" and r["sampler"] == "ancestral")
    assert float(ref["speedup_batch1"]) == 1.0
    assert (tmp_path / "sampling.png").stat().st_size > 10_000
    mlc = MlflowClient(f"sqlite:///{workdir / 'mlflow.db'}")
    exp = mlc.get_experiment_by_name("hdiff-bench")
    run = mlc.search_runs([exp.experiment_id])[0]
    for name in ("sampling/hgpmp/k1/success_rate", "sampling/hgpmp/k1/upper2/batch1_s",
                 "sampling/hgpmp/k1/i0_2/upper2/success_rate",
                 "upper_heldout/k2/eta0/waypoint_collision_rate",
                 "upper_heldout/full/pos_error"):
        assert name in run.data.metrics
    with (tmp_path / "selection.csv").open() as fh:   # calls per plan, both levels (smoke: 4)
        calls = {(r["method"], r["select_n"]): (r["upper_denoiser_calls"],
                                                r["lower_denoiser_calls"])
                 for r in csv.DictReader(fh)}
    assert calls[("hgpmp", "3")] == ("12", "4")        # 3 key sets, ranked by ξ; 1 plan
    assert calls[("gp_mean", "3")] == ("12", "0")
    assert calls[("diffuser_keycond", "3")] == ("12", "12")   # no prior: 3 full plans
    assert calls[("diffuser", "3")] == ("0", "12") and calls[("diffuser", "1")] == ("0", "4")
    assert "selection/hgpmp/n3/success_rate" in run.data.metrics
    heldout = (tmp_path / "upper_heldout.md").read_text()
    assert "| full | — |" in heldout and "| 2 | 0.0 |" in heldout and "| 2 | 1.0 |" in heldout


def test_bench_true_keys_reproduces_the_final_evaluation_then_plans_the_true_keys(
        workdir, trained, tmp_path):
    """Learned keys: the plans of each run's own final evaluation, bit for bit.  True keys:
    the plans' waypoints are the tasks' reference windows at the key times; ξ is the plan
    of gp_mean (won / lost 0 / 0); every success matches the scorer's."""
    import csv

    from hdiff.tasks import get_task

    run_bench("true_keys", "--experiment", "hdiff", "--scale", "smoke", "--tasks",
              "maze2d_umaze", "--methods", "hgpmp", "gp_mean", "diffuser_keycond",
              "--seeds", "0", "--tracking-uri", f"sqlite:///{workdir / 'mlflow.db'}",
              "--runs-dir", str(workdir / "runs"), "--n-tasks", "3", "--out", str(tmp_path))
    with (tmp_path / "true_keys.csv").open() as fh:
        rows = {(r["method"], r["keys"]): r for r in csv.DictReader(fh)}
    assert set(rows) == {(m, k) for m in ("hgpmp", "gp_mean", "diffuser_keycond")
                         for k in ("learned", "true")}
    plans_dir = tmp_path / "plans" / "maze2d_umaze"
    task = None
    for method in ("hgpmp", "gp_mean", "diffuser_keycond"):
        final = np.load(Path(trained[method]["out_dir"]) / "plans.npz")
        learned = np.load(plans_dir / method / "seed0_learned.npz")
        np.testing.assert_array_equal(learned["positions"], final["positions"])
        true = dict(np.load(plans_dir / method / "seed0_true.npz"))
        task = task or get_task(make_cfg(workdir, f"method={method}").task)
        ref = task.eval_conditions(3)["reference"]
        np.testing.assert_allclose(true["waypoints"], ref[:, task.spec.times[1:-1]])
        for keys, plans in (("learned", dict(learned)), ("true", true)):
            got = rows[method, keys]
            assert float(got["success"]) == pytest.approx(
                task.score(plans, closed_loop=False)["success_rate"])
            truth = np.sqrt(((plans["positions"] - ref[..., :2]) ** 2).sum(-1).mean(-1))
            assert float(got["plan_truth_rms"]) == pytest.approx(truth.mean(), rel=1e-5)
            window_ok = task.score({**plans, "positions": ref[..., :2]}, closed_loop=False)
            assert float(got["data_success"]) == pytest.approx(window_ok["success_rate"])
            n_ok = round(3 * float(got["success"]))            # a split of the plans by it
            assert n_ok == round(3 * float(got["data_success"])) + int(
                got["ok_window_fails"]) - int(got["fail_window_ok"])
    for keys in ("learned", "true"):
        gp = rows["gp_mean", keys]
        assert (gp["won"], gp["lost"], float(gp["plan_xi_rms"])) == ("0", "0", 0.0)
        assert gp["xi_success"] == gp["success"]
        assert rows["hgpmp", keys]["xi_success"] == gp["success"]   # the same ξ
        assert rows["diffuser_keycond", keys]["xi_success"] == ""    # no prior
    assert "| true |" in (tmp_path / "true_keys.md").read_text()
    import runpy

    from hdiff.cli.bench import BENCH_DIR

    true_keys = runpy.run_path(str(BENCH_DIR / "true_keys.py"))["TrueKeys"]
    cond = task.eval_conditions(3)
    with pytest.raises(ValueError, match="other evaluation tasks"):
        true_keys(task, cond, None).sample(cond["upper_cond"][::-1])
    with pytest.raises(ValueError, match="no reference windows"):
        true_keys(task, {k: v for k, v in cond.items() if k != "reference"}, None)


def test_upper_level_samples_with_the_requested_number_of_calls(workdir, trained):
    """``upper_steps=k``: the upper denoiser runs k times (DDIM), and the keys it yields
    are used by the lower level; None: its full chain (smoke: 4 steps)."""
    from omegaconf import OmegaConf

    from hdiff.pipeline.evaluate import plan_tasks
    from hdiff.pipeline.evaluate_run import load_with_upper

    cfg = OmegaConf.create({"runs_dir": str(workdir / "runs"),
                            "tracking_uri": f"sqlite:///{workdir / 'mlflow.db'}",
                            "upper_run": None,
                            "expect_task": "maze2d_umaze"})
    planner = load_with_upper(trained["hgpmp"]["train_run_id"], cfg)
    conditions = {k: v[:3] for k, v in planner.task.eval_conditions(3).items()}
    calls = []
    net = planner.upper.ema.module
    handle = net.register_forward_hook(lambda *_: calls.append(1))
    try:
        full = plan_tasks(planner, conditions, sample_steps=1)
        n_full, calls[:] = len(calls), []
        few = plan_tasks(planner, conditions, sample_steps=1, upper_steps=2)
    finally:
        handle.remove()
    assert n_full == planner.upper.diffusion.n_steps and len(calls) == 2
    assert few["plans"]["waypoints"].shape == full["plans"]["waypoints"].shape
    assert not np.allclose(few["plans"]["waypoints"], full["plans"]["waypoints"])
    with pytest.raises(ValueError, match="planner.upper_steps=99.*choose 1"):
        plan_tasks(planner, conditions, upper_steps=99)


def test_lower_level_can_train_on_the_upper_levels_own_samples(workdir, trained):
    """ablation=upper_keys (method.perturb=upper): every training window's waypoints are a
    sample of the attached upper level; the run trains, is its own run, and the task swaps
    exactly the waypoints (start, goal and key times stay)."""
    from hdiff.planners import checkpoints
    from hdiff.tasks import get_task

    out = run_training(make_cfg(workdir, "method=hgpmp", "ablation=upper_keys"))
    assert out["train_run_id"] != trained["hgpmp"]["train_run_id"]
    model = checkpoints.load(Path(out["model"]))
    assert model.config["method"]["perturb"] == "upper"
    task = get_task(make_cfg(workdir).task)
    batch = {"key_values": torch.zeros(2, 10, 4), "key_times": torch.arange(10).repeat(2, 1)}
    swapped = task.with_upper_keys(batch, torch.full((2, 8, 4), 7.0))
    assert torch.all(swapped["key_values"][:, 1:-1] == 7.0)
    assert torch.all(swapped["key_values"][:, [0, -1]] == 0.0)
    assert torch.all(batch["key_values"] == 0.0)                     # the input is kept
    with pytest.raises(ValueError, match="method.perturb must be"):
        run_training(make_cfg(workdir, "method=hgpmp", "method.perturb=gauss"))


def test_lower_level_can_train_on_the_upper_levels_measured_error_sets(workdir, trained):
    """ablation=error_keys (method.perturb=errors): dY resampled from the error sets the
    upper level's calibration keeps against K_y's reference (the nearest demonstrated
    keys by default); the run trains and is its own run; KUKA-like tasks refuse it."""
    from hdiff.planners import checkpoints
    from hdiff.tasks.base import Task

    out = run_training(make_cfg(workdir, "method=hgpmp", "ablation=error_keys"))
    assert out["train_run_id"] != trained["hgpmp"]["train_run_id"]
    model = checkpoints.load(Path(out["model"]))
    assert model.config["method"]["perturb"] == "errors"
    upper = checkpoints.load(Path(checkpoints.read(Path(out["model"]))["upper"]["model"]))
    checkpoints.attach_upper(model, upper)
    np.testing.assert_array_equal(model.error_sets(),
                                  np.asarray(upper.calibration["nearest"]["errors"], np.float32))
    assert model.error_sets().shape[1:] == (8, 4)
    with pytest.raises(ValueError, match="method.perturb=errors is not available"):
        Task.with_error_keys(model.task, {}, torch.Generator(), model.error_sets())


def test_lower_level_can_train_on_contact_free_windows_only(workdir, trained, capsys):
    """ablation=contact_free_windows (method.train_windows=contact_free): the lower level
    trains on the windows the scorer's wall check passes, as its own run, with the same
    upper level; KUKA-like tasks refuse it; a bad value fails before training."""
    from hdiff.planners import checkpoints
    from hdiff.tasks.base import Task

    out = run_training(make_cfg(workdir, "method=hgpmp", "ablation=contact_free_windows"))
    assert out["train_run_id"] != trained["hgpmp"]["train_run_id"]
    assert out["upper_run_id"] == trained["hgpmp"]["upper_run_id"]
    assert re.search(r"trains on \d+ of \d+ windows", capsys.readouterr().out)
    model = checkpoints.load(Path(out["model"]))
    assert model.config["method"]["train_windows"] == "contact_free"
    with pytest.raises(ValueError, match="method.train_windows=contact_free is not available"):
        Task.contact_free(model.task, None)
    with pytest.raises(ValueError, match="method.train_windows must be one of"):
        run_training(make_cfg(workdir, "method=hgpmp", "ablation=contact_free_windows",
                              "method.train_windows=free"))


def test_data_row_plans_each_tasks_own_held_out_window(workdir, trained):
    """method=data: nothing trains; its plans are the evaluation tasks' reference windows,
    scored by the same rule (the ceiling row)."""
    from hdiff.pipeline.evaluate import plan_tasks
    from hdiff.planners import checkpoints

    out = run_training(make_cfg(workdir, "method=data"))
    planner = checkpoints.load(Path(out["model"]))
    task = planner.task
    cond = task.eval_conditions(3, int(task.cfg.eval.seed))
    plans = plan_tasks(planner, cond)["plans"]
    np.testing.assert_allclose(plans["positions"], cond["reference"][..., :2], atol=1e-5)
    own = task.make_plans(cond["reference"], cond, {})
    got, want = task.score(plans, closed_loop=False), task.score(own, closed_loop=False)
    assert got == pytest.approx(want, rel=1e-5)    # float32 round trip through the normaliser
    mlc = MlflowClient(f"sqlite:///{workdir / 'mlflow.db'}")
    assert mlc.get_run(out["eval_run_id"]).data.tags["hdiff.method"] == "data"


def test_bench_upper_level_reports_held_out_figures_as_it_trains(workdir, trained, tmp_path):
    import csv
    run_bench("upper_level", "--task", "maze2d_umaze", "--experiment", "smoke", "--steps", "6",
              "--evals", "3", "6", "--n-windows", "5", "--data-dir", str(workdir / "data"),
              "--out", str(tmp_path), "--", "experiment.upper.prediction=x0",
              "experiment.upper.cond_freqs=2", "threads=1")
    with (tmp_path / "upper_level.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert [r["step"] for r in rows] == ["3", "6"]
    assert not (tmp_path / "upper_level.csv.tmp").exists()
    for r in rows:
        assert 0 <= float(r["waypoint_collision_rate"]) <= 1 and float(r["line_error"]) > 0


def test_nearest_calibration_leaves_out_the_choice_of_route(workdir, trained, tmp_path):
    """The upper level's calibration also holds ``nearest``: the error against the nearest
    demonstrated waypoint set (the window's own among them, so never above the error
    against the window's own keys in positions); ablation=ky_nearest uses its mean square;
    both hold a ``median`` estimate: the default takes the nearest one, ablation=ky_median
    the window's; an upper level measured before they existed gets them added when a lower
    level asks for one."""
    import shutil

    from hdiff.pipeline.upper_report import complete_calibration
    from hdiff.planners import checkpoints

    model = checkpoints.read(Path(trained["hgpmp"]["model"]))["upper"]["model"]
    cal = checkpoints.load(Path(model)).calibration
    truth, near = np.asarray(cal["key_var"]), np.asarray(cal["nearest"]["key_var"])
    assert near.shape == truth.shape == (10, 4)
    assert near[1:-1, :2].sum() <= truth[1:-1, :2].sum() + 1e-9
    np.testing.assert_array_equal(near[[0, -1]], truth[[0, -1]])     # start, goal: config
    out = run_training(make_cfg(workdir, "method=gp_mean", "ablation=ky_nearest"))
    from hdiff.pipeline.evaluate_run import load_with_upper

    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose("eval", overrides=[f"run={out['model']}", f"runs_dir={workdir / 'runs'}"])
    planner = load_with_upper(out["model"], cfg)
    assert planner.calibration() == cal["nearest"]
    for ablation, expect in (("ky_median", cal["median"]), ("none", cal["nearest"]["median"]),
                             ("ky_window_mean_square", cal)):
        out = run_training(make_cfg(workdir, "method=gp_mean", f"ablation={ablation}"))
        with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
            cfg = compose("eval", overrides=[f"run={out['model']}",
                                             f"runs_dir={workdir / 'runs'}"])
        assert load_with_upper(out["model"], cfg).calibration() == expect
        np.testing.assert_array_equal(np.asarray(expect["key_var"])[[0, -1]], truth[[0, -1]])
    old = tmp_path / "planner.pt"                                   # an older upper level
    shutil.copy(model, old)
    upper = checkpoints.load(old)
    del upper.config["calibration"]["nearest"], upper.config["calibration"]["median"]
    checkpoints.export(upper, old)
    upper = checkpoints.load(old)
    run_id = checkpoints.read(Path(trained["hgpmp"]["model"]))["upper"]["run_id"]
    complete_calibration(upper, old, make_cfg(workdir, "method=gp_mean"), run_id)
    again = checkpoints.load(old).calibration
    np.testing.assert_allclose(again["nearest"]["key_var"], cal["nearest"]["key_var"])
    np.testing.assert_allclose(again["median"]["key_var"], cal["median"]["key_var"])
