"""KUKA towers end to end at experiment=smoke: every method trains and is evaluated stage
by stage in pybullet, with a real sqlite MLflow store and a real ``.rrd`` of the staged
execution; the data row (the oracle from the executed state) builds every tower."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
from mlflow import MlflowClient

from hdiff.pipeline.train import run_training
from hdiff.tasks.kuka_tower.goals import KINDS
from tests.planners.test_pipeline import make_cfg

os.environ.setdefault("MLFLOW_DISABLE_TELEMETRY", "true")
METHODS = ("data", "gp_mean", "hgpmp", "diffuser", "diffuser_keycond", "edmp")


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    return tmp_path_factory.mktemp("pipeline_kuka_tower")


@pytest.fixture(scope="module")
def trained(workdir):
    return {m: run_training(make_cfg(workdir, f"method={m}", task="kuka_tower"))
            for m in METHODS}


@pytest.mark.parametrize("method", METHODS)
def test_every_method_builds_towers_stage_by_stage(workdir, trained, method):
    out = trained[method]
    mlc = MlflowClient(f"sqlite:///{workdir / 'mlflow.db'}")
    metrics = mlc.get_run(out["eval_run_id"]).data.metrics
    for kind in KINDS:
        for m in ("partial_credit", "full_tower_rate", "pairs_standing",
                  "first_failure_stage1", "first_failure_grasp"):
            assert f"eval/{kind}_{m}" in metrics, (kind, m)
    run_dir = Path(out["out_dir"])
    plans = np.load(run_dir / "plans.npz")
    e = 3 * len(KINDS)                    # smoke: 3 episodes per tower task
    assert plans["joints"].shape == (e, 3, 128, 7)
    assert plans["recorded_block_poses"].shape == (6, 3, 128, 4, 7)   # the pictures'
    assert plans["final_poses"].shape == (e, 3, 4, 7)
    # stage s + 1 starts where pybullet left stage s: its conditions are the read-back state
    np.testing.assert_allclose(plans["q0"][:, 1:], plans["final_joints"][:, :-1], atol=1e-6)
    np.testing.assert_allclose(plans["blocks"][:, 1:], plans["final_poses"][:, :-1], atol=1e-6)
    credit = np.mean(plans["made"])
    assert metrics["eval/partial_credit"] == pytest.approx(credit)
    assert (run_dir / "rollouts.rrd").stat().st_size > 10_000
    if method == "data":
        assert credit == 1.0 and plans["full_tower"].all()


def test_report_tables_the_towers_from_the_store(workdir, trained):
    from analysis.runs import load_runs
    from analysis.table_towers import KINDS as TABLE_KINDS
    from analysis.table_towers import towers_table

    runs = load_runs(f"sqlite:///{workdir / 'mlflow.db'}", experiment="hdiff")
    table = towers_table(runs)
    assert len(table.rows) == len(TABLE_KINDS) * len(runs.methods)
    oracle = [r for r in table.rows if r[1].startswith("Oracle")]
    assert [r[0] for r in oracle] == list(TABLE_KINDS)
    assert all(r[2] == "1.00" and r[3].startswith("1.00") for r in oracle)
    assert table.to_markdown().startswith("### KUKA towers: partial credit")


def test_the_staged_execution_replays_with_hdiff_replay(workdir, trained, tmp_path, capsys):
    from rerun.chunk import RrdReader

    from hdiff.cli.replay import main as replay

    out = trained["hgpmp"]
    store = f"sqlite:///{workdir / 'mlflow.db'}"
    assert replay([out["train_run_id"], "--tracking-uri", store, "--dest", str(tmp_path),
                   "--print-only"]) == 0
    assert out["eval_run_id"] in capsys.readouterr().out
    # one timeline across the 3 stages: the blocks move on steps 0 .. 3·128 − 1
    steps = [t for chunk in RrdReader(Path(out["out_dir"]) / "rollouts.rrd").stream()
             if chunk.entity_path == "/world/episode_0/blocks" and not chunk.is_static
             for t in chunk.to_record_batch().column("step").to_pylist()]
    assert sorted(steps) == list(range(3 * 128))
