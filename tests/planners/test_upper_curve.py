"""The upper level's held-out budget curve (``experiment.upper.report.every``;
hdiff/pipeline/callbacks.py ``UpperCurveCallback``): a real smoke ``hdiff-train`` logs
``upper_curve/*`` at every N-th step and the last, its last point is the final report's
(the same windows, weights and sampler seed), ``hdiff-report --what upper_curve`` turns it
into a table, a CSV and a figure, it leaves the run identity alone, and a bad value is
refused by name."""

from __future__ import annotations

import csv
import os
import subprocess
import sys
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir

from hdiff.cli import CONF_DIR
from hdiff.pipeline.config import upper_config, validate

os.environ.setdefault("MLFLOW_DISABLE_TELEMETRY", "true")
TRAIN = str(Path(sys.executable).parent / "hdiff-train")
REPORT = str(Path(sys.executable).parent / "hdiff-report")


def compose_train(*over: str):
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return compose("train", overrides=["task=maze2d_umaze", "experiment=smoke",
                                           "method=gp_mean", *over])


def test_the_curve_is_off_by_default_and_outside_the_identity():
    plain, curved = compose_train(), compose_train("experiment.upper.report.every=2")
    assert plain.experiment.upper.report.every == 0
    assert upper_config(plain, {}) == upper_config(curved, {})


def test_a_negative_period_is_refused_by_name():
    with pytest.raises(ValueError, match=r"experiment.upper.report.every must be an integer "
                                         r">= 0, got -1"):
        validate(compose_train("experiment.upper.report.every=-1"))


def test_a_smoke_training_logs_the_curve_and_ends_on_the_final_report(tmp_path):
    store = f"sqlite:///{tmp_path / 'mlflow.db'}"
    cmd = [TRAIN, "task=maze2d_umaze", "experiment=smoke", "method=gp_mean",
           "experiment.upper.steps=5", "experiment.upper.report.every=2",
           "experiment.upper.report.n_windows=40", f"data_dir={tmp_path / 'data'}",
           f"runs_dir={tmp_path / 'runs'}", f"tracking_uri={store}", "threads=1",
           "experiment.auto_datagen=true", "progress_bar=false"]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    for step in (2, 4, 5):
        assert f"[hdiff] upper level at step {step}, 40 held-out windows: " in done.stdout

    from mlflow import MlflowClient

    mlc = MlflowClient(store)
    (upper,) = mlc.search_runs([mlc.get_experiment_by_name("hdiff").experiment_id],
                               filter_string="tags.`hdiff.role` = 'upper'")
    final = upper.data.metrics
    for name in ("waypoint_collision_rate", "segment_collision_rate", "pos_error",
                 "line_error"):
        history = mlc.get_metric_history(upper.info.run_id, f"upper_curve/{name}")
        assert sorted(m.step for m in history) == [2, 4, 5], name
        last = max(history, key=lambda m: m.step).value
        assert last == pytest.approx(final[f"upper/{name}"], rel=1e-9, abs=1e-12), name
    assert not any(k.startswith("upper_curve/pos_error_") for k in final)

    out = tmp_path / "report"
    done = subprocess.run([REPORT, "--tracking-uri", store, "--experiment", "hdiff", "--what",
                           "upper_curve", "--out", str(out)], capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    with (out / "upper_curve.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert [int(r["step"]) for r in rows] == [2, 4, 5]
    assert {r["upper_run"] for r in rows} == {upper.info.run_id}
    last = rows[-1]
    assert float(last["waypoint_collision_rate"]) == pytest.approx(
        final["upper/waypoint_collision_rate"])
    assert float(last["pos_ratio"]) == pytest.approx(
        final["upper/pos_error"] / final["upper/line_error"])
    assert (out / "upper_curve.png").stat().st_size > 0 and (out / "upper_curve.pdf").exists()
    table = (out / "upper_curve.md").read_text()
    assert "| Maze2D U-Maze | 0 | 5 |" in table or "| 0 | 5 |" in table
    assert "![upper_curve](upper_curve.png)" in (out / "report.md").read_text()


def test_extend_upper_continues_a_shorter_run_into_one_curve(tmp_path):
    """``extend_upper=true`` (hdiff/pipeline/extend.py): a 6-step upper level restores the
    finished 4-step one and trains on; its history reads as one 6-step run, its point at
    step 4 repeats the source's (an exact restore), and the source is left as it was."""
    from mlflow import MlflowClient

    from hdiff.pipeline.train import run_training

    store = f"sqlite:///{tmp_path / 'mlflow.db'}"
    common = ("experiment.upper.report.every=2", "experiment.upper.report.n_windows=40",
              f"data_dir={tmp_path / 'data'}", f"runs_dir={tmp_path / 'runs'}",
              f"tracking_uri={store}", "experiment.auto_datagen=true", "progress_bar=false",
              "experiment.eval.final_tasks=0")
    short = run_training(compose_train(*common))["upper_run_id"]
    long = run_training(compose_train(*common, "experiment.upper.steps=6",
                                      "extend_upper=true"))["upper_run_id"]
    assert long != short
    mlc = MlflowClient(store)
    assert mlc.get_run(long).data.tags["hdiff.extends"] == short
    assert "hdiff.extends" not in mlc.get_run(short).data.tags
    loss = [m.step for m in mlc.get_metric_history(long, "upper/loss")]
    assert sorted(loss) == [0, 1, 2, 3, 4, 5]                   # once each, as one run
    assert [m.step for m in mlc.get_metric_history(short, "upper/loss")] == [0, 1, 2, 3]
    for name in ("waypoint_collision_rate", "pos_error"):
        src = {m.step: m.value for m in mlc.get_metric_history(short, f"upper_curve/{name}")}
        ext = {m.step: m.value for m in mlc.get_metric_history(long, f"upper_curve/{name}")}
        assert sorted(src) == [2, 4] and sorted(ext) == [2, 4, 6], name
        assert ext[2] == src[2] and ext[4] == pytest.approx(src[4], rel=1e-9, abs=1e-12)
    import torch

    ckpt = torch.load(tmp_path / "runs" / long / "checkpoints" / "last.ckpt",
                      weights_only=False, map_location="cpu")
    assert ckpt["global_step"] == 6
    again = run_training(compose_train(*common, "experiment.upper.steps=6",
                                       "extend_upper=true"))["upper_run_id"]
    assert again == long                                         # finished: reused as is


def test_a_cosine_rate_has_no_shorter_twin():
    """The cosine rate's length is part of the config, so its identity at fewer steps is
    another run's: ``extend_upper`` never continues one."""
    from hdiff.pipeline.train import identity

    cfg = compose_train("experiment.upper.lr_schedule=cosine", "experiment.upper.steps=6")
    exp = {"upper": {"steps": 4, "batch_size": 8}, "batch_size": 8}
    shorter = compose_train("experiment.upper.lr_schedule=cosine", "experiment.upper.steps=4")
    assert (identity(upper_config(cfg, {}), "upper", exp)
            != identity(upper_config(shorter, {}), "upper", exp))
