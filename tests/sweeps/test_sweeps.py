"""Sweep files: every job composes; two tiny jobs per file run end to end (two of them in
parallel against one sqlite store); a re-launch skips finished jobs.  Ablation files:
each composes and names itself; the method ablations change one setting each."""

from __future__ import annotations

import itertools
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from mlflow import MlflowClient
from omegaconf import OmegaConf

from analysis.runs import expected_values
from hdiff.cli import CONF_DIR
from hdiff.nets.build import build_net
from hdiff.nets.keynets import KeyMLP, KeyTransformer
from hdiff.pipeline.callbacks import curve_steps
from hdiff.pipeline.config import lower_config, upper_config, validate
from hdiff.pipeline.sweep import launch_grid, sweep_parent

SWEEPS = CONF_DIR.parent / "sweeps"
FILES = sorted(p.stem for p in SWEEPS.glob("*.yaml"))
TRAIN = str(Path(sys.executable).parent / "hdiff-train")


def jobs(name: str) -> list[list[str]]:
    """The override list of every job of a sweep file (fixed keys + one grid point)."""
    spec = OmegaConf.load(SWEEPS / f"{name}.yaml")
    def flat(node, prefix=""):   # nested keys (planner: {select_n: 8}) as dotted overrides
        for k, v in node.items():
            if OmegaConf.is_dict(v):
                yield from flat(v, f"{prefix}{k}.")
            else:
                yield f"{prefix}{k}={v}"

    fixed = list(flat({k: v for k, v in spec.items() if k not in {"defaults", "hydra"}}))
    params = spec.hydra.sweeper.params
    axes = [[f"{k}={v}" for v in str(vals).split(",")] for k, vals in params.items()]
    return [fixed + list(point) for point in itertools.product(*axes)]


def test_sweep_files_exist():
    assert {"table1", "table2", "training_efficiency", "ablations"} <= set(FILES)


@pytest.mark.parametrize("name", FILES)
@pytest.mark.parametrize("scale", ["smoke", "cpu", "paper"])
def test_every_job_composes(name, scale):
    grid = jobs(name)
    assert grid
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        for overrides in grid:
            cfg = compose("train", overrides=[*overrides, f"experiment={scale}"])
            assert cfg.sweep == name and cfg.resume is True
            assert cfg.experiment.name == scale


def test_kuka_cpu_protocol_changes_every_lower_level_and_no_upper_level():
    """conf/experiment_task/cpu_kuka_stack.yaml: 8000 steps at lr 1e-3 for every method's
    lower level on KUKA; the upper level keeps cpu.yaml's lr, so its trained runs (and
    calibration) are shared with the 4000-step protocol; experiment.upper.lr overrides it."""
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        maze = compose("train", overrides=["task=maze2d_umaze", "experiment=cpu"])
        for method in ("diffuser", "diffuser_keycond", "edmp", "hgpmp", "gp_mean"):
            cfg = compose("train", overrides=["task=kuka_stack", f"method={method}",
                                              "experiment=cpu"])
            validate(cfg)
            assert (cfg.experiment.steps, cfg.experiment.lr) == (8000, 1e-3)
            assert lower_config(cfg, {})["optim"]["lr"] == 1e-3
            assert upper_config(cfg, {})["optim"] == upper_config(maze, {})["optim"]
        assert cfg.experiment.upper == {**maze.experiment.upper, "lr": 2e-4}
        assert upper_config(maze, {})["optim"]["lr"] == maze.experiment.lr  # null: lr
        cfg = compose("train", overrides=["task=kuka_stack", "experiment=cpu",
                                          "experiment.upper.lr=5e-4"])
        assert upper_config(cfg, {})["optim"]["lr"] == 5e-4
        for bad in ("experiment.upper.lr=0", "experiment.lr=-1"):
            cfg = compose("train", overrides=["task=kuka_stack", "experiment=cpu", bad])
            with pytest.raises(ValueError, match=bad.split("=")[0] + " must be > 0"):
                validate(cfg)


def launch(workdir: Path, name: str, *overrides: str, n_jobs: int = 0, rc: int = 0) -> str:
    cmd = [TRAIN, "--config-dir", str(SWEEPS), "--config-name", name, "experiment=smoke",
           f"data_dir={workdir / 'data'}", f"tracking_uri=sqlite:///{workdir / 'mlflow.db'}",
           f"runs_dir={workdir / 'runs'}", "experiment.eval.final_tasks=2", *overrides]
    if n_jobs:
        cmd += ["hydra/launcher=joblib", f"hydra.launcher.n_jobs={n_jobs}"]   # fair share
    env = {**os.environ, "MLFLOW_DISABLE_TELEMETRY": "true"}
    out = subprocess.run(cmd, cwd=workdir, capture_output=True, text=True, timeout=900,
                         env=env)
    assert out.returncode == rc, out.stdout[-3000:] + out.stderr[-3000:]
    return out.stdout + out.stderr


def lower_runs(workdir: Path, sweep: str):
    mlc = MlflowClient(f"sqlite:///{workdir / 'mlflow.db'}")
    exp = mlc.get_experiment_by_name("hdiff-sweeps")
    return mlc.search_runs([exp.experiment_id],
                           filter_string=f"tags.`hdiff.sweep.{sweep}` = '1' "
                                         "and tags.`hdiff.role` = 'lower'")


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    return tmp_path_factory.mktemp("sweeps")


def test_table1_two_parallel_jobs_land_and_relaunch_skips(workdir):
    grid = ["hydra.sweeper.params.task=maze2d_umaze", "hydra.sweeper.params.seed=0",
            "hydra.sweeper.params.method='diffuser,hgpmp'"]
    launch(workdir, "table1", *grid, n_jobs=2)
    runs = lower_runs(workdir, "table1")
    assert sorted(r.data.tags["hdiff.method"] for r in runs) == ["diffuser", "hgpmp"]
    assert all(r.info.status == "FINISHED" and "hdiff.eval_run" in r.data.tags for r in runs)
    mlc = MlflowClient(f"sqlite:///{workdir / 'mlflow.db'}")
    parents = {r.data.tags["mlflow.parentRunId"] for r in runs}
    assert len(parents) == 1
    parent = mlc.get_run(parents.pop())
    assert parent.data.tags["hdiff.role"] == "sweep" and parent.info.status == "FINISHED"
    n_before = len(mlc.search_runs([runs[0].info.experiment_id]))
    log = launch(workdir, "table1", *grid)
    assert log.count("reusing finished lower run") == 2
    assert len(mlc.search_runs([runs[0].info.experiment_id])) == n_before


@pytest.mark.parametrize(("name", "grid"), [
    ("table2", ["hydra.sweeper.params.task=maze2d_umaze", "hydra.sweeper.params.seed=0",
                "hydra.sweeper.params.method='edmp,gp_mean'"]),
    ("training_efficiency", ["hydra.sweeper.params.task=kuka_stack",
                             "hydra.sweeper.params.seed=0",
                             "hydra.sweeper.params.method='diffuser,edmp'"]),
    ("ablations", ["seed=0", "ablation=fixed_ky,eps_prediction,waypoints_4"]),  # CLI form
])
def test_tiny_jobs_per_sweep(workdir, name, grid):
    launch(workdir, name, *grid)
    runs = lower_runs(workdir, name)
    assert len(runs) == (3 if name == "ablations" else 2)
    assert all(r.info.status == "FINISHED" for r in runs)
    if name == "training_efficiency":   # saved points; EDMP scores Diffuser's network
        mlc = MlflowClient(f"sqlite:///{workdir / 'mlflow.db'}")
        by = {r.data.tags["hdiff.method"]: r for r in runs}
        assert by["edmp"].data.tags["hdiff.weights_of"] == by["diffuser"].info.run_id
        for run in runs:
            steps = {m.step for m in mlc.get_metric_history(run.info.run_id,
                                                            "curve/success_rate")}
            assert steps == set(curve_steps(int(run.data.params["experiment.steps"]), 6))
    if name == "ablations":
        assert {r.data.tags["hdiff.ablation"] for r in runs} == {"fixed_ky", "eps_prediction",
                                                                 "waypoints_4"}
        mlc = MlflowClient(f"sqlite:///{workdir / 'mlflow.db'}")
        parent = mlc.get_run(runs[0].data.tags["mlflow.parentRunId"]).data.params
        assert parent["sweep.params.ablation"] == "fixed_ky,eps_prediction,waypoints_4"
        assert parent["sweep.params.seed"] == "0"


def test_a_sweep_whose_job_fails_ends_its_parent_failed(tmp_path):
    log = launch(tmp_path, "table2", "hydra.sweeper.params.task=maze2d_umaze",
                 "hydra.sweeper.params.seed=0", "hydra.sweeper.params.method=gp_mean",
                 "experiment.upper.batch_size=0", rc=1)
    parent_id = re.search(r"sweep table2: parent MLflow run (\w+)", log).group(1)
    mlc = MlflowClient(f"sqlite:///{tmp_path / 'mlflow.db'}")
    assert mlc.get_run(parent_id).info.status == "FAILED"
    assert f"sweep parent run {parent_id}: FAILED" in log


def test_launch_grid_takes_the_command_line_values():
    params = OmegaConf.create({"task": "a,b,c", "method": "x,y", "seed": "0,1,2"})
    grid = launch_grid(params, ["task=a,c", "experiment=cpu", "seed=0", "+extra=1,2"])
    assert grid == {"task": "a,c", "method": "x,y", "seed": "0", "extra": "1,2"}


def test_a_sweep_launched_in_parts_expects_every_launch(tmp_path):
    """Each launch records its grid on the one parent run; the report's expected grid is
    their union (the first launch's alone left later methods out, reporting 0 missing)."""
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    exp = MlflowClient(uri).create_experiment("e")
    first = sweep_parent(uri, exp, "s", {"task": "maze2d_medium", "method": "gp_mean,hgpmp",
                                         "seed": "0"})
    again = sweep_parent(uri, exp, "s", {"task": "maze2d_large", "method": "diffuser",
                                         "seed": "1,0"})
    assert again == first
    parent = MlflowClient(uri).get_run(first)
    assert parent.data.params["sweep.params.method"] == "gp_mean,hgpmp"   # the first, kept
    assert expected_values([parent], "method") == ["gp_mean", "hgpmp", "diffuser"]
    assert expected_values([parent], "task") == ["maze2d_medium", "maze2d_large"]
    assert expected_values([parent], "seed") == ["0", "1"]
    assert expected_values([parent], "ablation") == []


def test_maze_cpu_upper_levels_are_set_per_maze():
    """conf/experiment_task/cpu_maze2d_{medium,large}.yaml: their upper levels are the
    KeyTransformer (4 / 8 layers), predict x0, see Fourier features of start and goal and
    train 10k / 40k steps at lr 1e-3 (chosen on held-out windows, results/cpu/README.md);
    the upper_steps_{20k,40k} ablations set other budgets and nothing else, upper_deep 8
    transformer layers and upper_4_layers 4 and nothing else (on large the former is the
    default's config, the latter its net before 2026-12-22); umaze keeps
    cpu.yaml's eps key-MLP upper level, so its Table I runs stay valid; the lower levels are
    cpu.yaml's on every maze."""
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        umaze = compose("train", overrides=["task=maze2d_umaze", "experiment=cpu"])
        assert upper_config(umaze, {})["model"]["prediction"] == "eps"
        assert upper_config(umaze, {})["model"]["cond_freqs"] == 0
        assert isinstance(build_net(umaze.experiment.upper.net, length=8, channels=4,
                                    cond_dim=64), KeyMLP)
        for maze, steps, other, layers in (("medium", 10000, "40k", 4),
                                           ("large", 40000, "20k", 8)):
            cfg = compose("train", overrides=[f"task=maze2d_{maze}", "experiment=cpu",
                                              "method=hgpmp"])
            validate(cfg)
            up = upper_config(cfg, {})
            assert (up["model"]["prediction"], up["model"]["cond_freqs"]) == ("x0", 4)
            assert (cfg.experiment.upper.steps, up["optim"]["lr"]) == (steps, 1e-3)
            net = build_net(cfg.experiment.upper.net, length=8, channels=4, cond_dim=64)
            assert isinstance(net, KeyTransformer) and len(net.encoder.layers) == layers
            assert net.inp.out_features == 128
            assert lower_config(cfg, {})["optim"] == lower_config(umaze, {})["optim"]
            budget = compose("train", overrides=[f"task=maze2d_{maze}", "experiment=cpu",
                                                 "method=hgpmp", f"ablation=upper_steps_{other}"])
            validate(budget)     # the ablation comes after the per-maze file: its budget wins
            assert budget.experiment.upper.steps == int(other[:-1]) * 1000 != steps
            assert upper_config(budget, {})["model"] == up["model"]
            assert lower_config(budget, {}) == lower_config(cfg, {})
        assert upper_config(compose("train", overrides=[
            "task=maze2d_large", "experiment=cpu", "method=hgpmp", "ablation=upper_deep"]),
            {}) == up                                   # large's default is the deep net
        for maze, ablation, layers in (("medium", "upper_deep", 8),
                                       ("large", "upper_4_layers", 4)):
            base = compose("train", overrides=[f"task=maze2d_{maze}", "experiment=cpu",
                                               "method=hgpmp"])
            other = compose("train", overrides=[f"task=maze2d_{maze}", "experiment=cpu",
                                                "method=hgpmp", f"ablation={ablation}"])
            validate(other)      # the depth changes; width and everything else as the default
            net = build_net(other.experiment.upper.net, length=8, channels=4, cond_dim=64)
            assert isinstance(net, KeyTransformer) and len(net.encoder.layers) == layers
            assert net.inp.out_features == 128
            assert {k: v for k, v in upper_config(other, {})["model"].items() if k != "net"} == \
                {k: v for k, v in upper_config(base, {})["model"].items() if k != "net"}
            assert other.experiment.upper.steps == base.experiment.upper.steps
            assert lower_config(other, {}) == lower_config(base, {})
        for bad, match in (("experiment.upper.prediction=v", "experiment.upper.prediction"),
                           ("experiment.upper.cond_freqs=-1", "experiment.upper.cond_freqs")):
            cfg = compose("train", overrides=["task=maze2d_medium", "experiment=cpu", bad])
            with pytest.raises(ValueError, match=match):
                validate(cfg)


ABLATIONS = sorted(p.stem for p in (CONF_DIR / "ablation").glob("*.yaml"))


def hgpmp_config(ablation: str, task: str = "maze2d_medium"):
    """The train config of hgpmp on ``task`` at cpu scale with one ablation file."""
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return compose("train", overrides=[f"task={task}", "experiment=cpu",
                                           "method=hgpmp", f"ablation={ablation}"])


@pytest.mark.parametrize("ablation", ABLATIONS)
def test_every_ablation_composes_and_names_itself(ablation):
    """Every conf/ablation file composes with hgpmp on medium at cpu scale, passes the
    config check and tags its runs with its own file name (the tables' row label)."""
    cfg = hgpmp_config(ablation)
    validate(cfg)
    assert cfg.ablation_name == ablation


@pytest.mark.parametrize("ablation, key, value", [
    ("mse_x0.1", "mse_weight", 0.1), ("mse_x0.01", "mse_weight", 0.01),
    ("mahalanobis_only", "mse_weight", 0.0),
    ("inpaint_endpoints", "inpaint", True), ("residual_projected", "residual", "projected"),
])
def test_method_ablations_change_only_their_setting(ablation, key, value):
    """The loss-weight ablations (mse_x0.*, mahalanobis_only: eq. 16 alone), start/goal
    inpainting and the key-projected residual each change one setting of hgpmp's method
    config against the default, and nothing else."""
    def method(name):
        return OmegaConf.to_container(hgpmp_config(name).method, resolve=True)

    base = method("none")
    assert base[key] != value
    assert method(ablation) == {**base, key: value}


@pytest.mark.parametrize("task_name", ["maze2d_umaze", "maze2d_medium", "maze2d_large"])
def test_density_ablations_change_only_the_number_of_waypoints(task_name):
    """The key-density sweep (issue 19, item 1): each waypoints_<n> file sets the task's
    number of waypoints and leaves the rest of the task and the method as they are, and
    on every maze the files hold its default and at least two other settings."""
    def parts(ablation):
        cfg = hgpmp_config(ablation, task_name)
        return (OmegaConf.to_container(cfg.task, resolve=True),
                OmegaConf.to_container(cfg.method, resolve=True))

    task, method = parts("none")
    settings = sorted(int(a.split("_")[1]) for a in ABLATIONS if a.startswith("waypoints_"))
    assert task["n_waypoints"] in settings and len(settings) >= 3
    for n in settings:
        assert parts(f"waypoints_{n}") == ({**task, "n_waypoints": n}, method)
