"""EDMP reuses Diffuser's network: the two train bit-identical networks under the same
seed, so an EDMP job with a finished Diffuser run copies it and scores its saved curve
points instead of training; the training-efficiency points themselves."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
from mlflow import MlflowClient

from hdiff.pipeline.callbacks import curve_steps
from hdiff.pipeline.train import run_training
from hdiff.planners import checkpoints
from tests.planners.test_pipeline import make_cfg

CURVE = ["experiment.steps=8", "experiment.eval.curve_points=3"]


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    return tmp_path_factory.mktemp("reuse")


def test_curve_steps_double_up_to_the_budget():
    assert curve_steps(8000, 6) == [250, 500, 1000, 2000, 4000, 8000]
    assert curve_steps(5, 4) == [1, 2, 5] and curve_steps(10, 0) == []   # coinciding: once


def test_diffuser_and_edmp_train_identical_networks(workdir):
    diffuser = run_training(make_cfg(workdir, "method=diffuser", *CURVE))
    edmp = run_training(make_cfg(workdir, "method=edmp", "reuse_weights=false", *CURVE))
    a = checkpoints.read(Path(diffuser["model"]))["state_dict"]
    b = checkpoints.read(Path(edmp["model"]))["state_dict"]
    assert a.keys() == b.keys()
    assert all(torch.equal(a[k], b[k]) for k in a)


def test_edmp_reuses_a_finished_diffuser_run_and_scores_its_curve(workdir):
    mlc = MlflowClient(f"sqlite:///{workdir / 'mlflow.db'}")
    alone = run_training(make_cfg(workdir, "method=edmp", "mlflow_experiment=no_diffuser",
                                  *CURVE))
    assert "hdiff.weights_of" not in mlc.get_run(alone["train_run_id"]).data.tags   # trained
    source = run_training(make_cfg(workdir, "method=diffuser", "mlflow_experiment=reuse",
                                   *CURVE))
    edmp = run_training(make_cfg(workdir, "method=edmp", "mlflow_experiment=reuse", *CURVE))
    run = mlc.get_run(edmp["train_run_id"])
    assert run.data.tags["hdiff.weights_of"] == source["train_run_id"]
    assert run.info.status == "FINISHED" and "train/loss" not in run.data.metrics
    a = checkpoints.read(Path(source["model"]))["state_dict"]
    b = checkpoints.read(Path(edmp["model"]))["state_dict"]
    assert all(torch.equal(a[k], b[k]) for k in a)
    steps = [m.step for m in mlc.get_metric_history(edmp["train_run_id"], "curve/success_rate")]
    assert sorted(steps) == curve_steps(8, 3)
    assert mlc.get_run(edmp["eval_run_id"]).data.tags["hdiff.eval_kind"] == "final"


def test_last_curve_point_is_the_final_evaluation(workdir):
    out = run_training(make_cfg(workdir, "method=diffuser", "mlflow_experiment=curve", *CURVE))
    mlc = MlflowClient(f"sqlite:///{workdir / 'mlflow.db'}")
    curve = mlc.get_run(out["train_run_id"]).data.metrics
    final = mlc.get_run(out["eval_run_id"]).data.metrics
    for key in ("success_rate", "roughness", "velocity_mae"):
        assert curve[f"curve/{key}"] == pytest.approx(final[f"eval/{key}"], rel=1e-6)
    files = {p.name for p in (Path(out["model"]).parent / "curve").glob("*.pt")}
    assert files == {f"step_{k}.pt" for k in curve_steps(8, 3)}
