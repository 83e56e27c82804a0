"""MLflow helpers against a real SQLite store (the ``store`` fixture in conftest.py)."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import pytest  # noqa: E402

from hdiff.tracking import (  # noqa: E402
    client,
    download_artifact,
    flatten_config,
    get_or_create_experiment,
    log_figure,
    log_file,
    log_metrics,
    log_params,
    make_logger,
)


@pytest.fixture(scope="module")
def run(store: str) -> tuple[str, Path]:
    """A run with params, step metrics, a file and a figure."""
    exp = get_or_create_experiment("hdiff-test", store)
    mlc = client(store)
    run_id = mlc.create_run(exp, tags={"task": "maze2d_umaze"}).info.run_id
    cfg = {"unet": {"dim": 16, "dim_mults": [1, 2, 4]}, "grid": list(range(150)), "doc": "d" * 900}
    log_params(mlc, run_id, flatten_config(cfg))
    for step in range(3):
        log_metrics(mlc, run_id, {"train/loss": 1.0 / (step + 1), "eval/success": step}, step)
    src = Path(store[len("sqlite:///") :]).parent / "plans.txt"
    src.write_text("plan")
    log_file(mlc, run_id, src)
    fig, ax = plt.subplots()
    ax.plot([0, 1], [1, 0])
    log_figure(mlc, run_id, fig, "figures/plans.png")
    plt.close(fig)
    return run_id, src


def test_experiment_is_created_once_with_artifacts_beside_the_db(store: str) -> None:
    first = get_or_create_experiment("hdiff-test", store)
    assert get_or_create_experiment("hdiff-test", store) == first
    loc = client(store).get_experiment(first).artifact_location
    db_dir = Path(store[len("sqlite:///") :]).parent
    assert loc == (db_dir / "mlartifacts" / "hdiff-test").as_uri()


def test_explicit_artifact_location_and_deleted_experiment(store: str, tmp_path: Path) -> None:
    exp = get_or_create_experiment("hdiff-explicit", store, artifact_location=str(tmp_path))
    assert client(store).get_experiment(exp).artifact_location == tmp_path.as_uri()
    client(store).delete_experiment(exp)
    with pytest.raises(ValueError, match="mlflow experiments restore"):
        get_or_create_experiment("hdiff-explicit", store)


def test_params_metrics_and_artifacts_read_back(store: str, run: tuple[str, Path]) -> None:
    run_id, _ = run
    mlc = client(store)
    data = mlc.get_run(run_id).data
    assert {k: data.params[k] for k in ("unet.dim", "unet.dim_mults.2", "grid.149")} == {
        "unet.dim": "16",
        "unet.dim_mults.2": "4",
        "grid.149": "149",
    }
    assert len(data.params) == 155 and data.params["doc"] == "d" * 900
    history = mlc.get_metric_history(run_id, "train/loss")
    assert [(m.step, round(m.value, 4)) for m in history] == [(0, 1.0), (1, 0.5), (2, 0.3333)]
    assert {f.path for f in mlc.list_artifacts(run_id)} == {"plans.txt", "figures"}
    assert [f.path for f in mlc.list_artifacts(run_id, "figures")] == ["figures/plans.png"]
    png = Path(mlc.get_run(run_id).info.artifact_uri.removeprefix("file://")) / "figures/plans.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_download_artifact_and_its_errors(store: str, run: tuple[str, Path], tmp_path) -> None:
    run_id, _ = run
    got = download_artifact(run_id, "plans.txt", tmp_path, store)
    assert got == tmp_path / "plans.txt" and got.read_text() == "plan"
    with pytest.raises(FileNotFoundError, match=r"no artifact 'rollouts.rrd'.*plans.txt"):
        download_artifact(run_id, "rollouts.rrd", tmp_path, store)
    with pytest.raises(ValueError, match="no MLflow run 'deadbeef'"):
        download_artifact("deadbeef", "plans.txt", tmp_path, store)
    with pytest.raises(FileNotFoundError, match="no such file"):
        log_file(client(store), run_id, tmp_path / "missing.npz")


def test_lightning_logger_logs_tags_and_resumes(store: str) -> None:
    tags = {"task": "maze2d_umaze", "method": "diffuser", "seed": 0, "scale": "smoke"}
    logger = make_logger("hdiff-lightning", "diffuser-s0", tags, store)
    logger.log_hyperparams({"lr": 2e-4})
    logger.log_metrics({"train/loss": 0.5}, step=1)
    run_id = logger.run_id
    logger.finalize("success")
    resumed = make_logger("hdiff-lightning", tracking_uri=store, run_id=run_id)
    resumed.log_metrics({"train/loss": 0.25}, step=2)
    assert resumed.run_id == run_id
    resumed.finalize("success")
    run = client(store).get_run(run_id)
    assert {k: run.data.tags[k] for k in tags} == {k: str(v) for k, v in tags.items()}
    assert run.data.tags["mlflow.runName"] == "diffuser-s0"
    assert run.data.params == {"lr": "0.0002"}
    steps = [m.step for m in client(store).get_metric_history(run_id, "train/loss")]
    assert steps == [1, 2]
    exp = client(store).get_experiment(run.info.experiment_id)
    assert exp.artifact_location.endswith("/mlartifacts/hdiff-lightning")
    with pytest.raises(ValueError, match="no MLflow run"):
        make_logger("hdiff-lightning", tracking_uri=store, run_id="0" * 32)


WRITER = textwrap.dedent(
    """
    import sys
    from hdiff.tracking import client, get_or_create_experiment, log_metrics, retry_locked
    store, name = sys.argv[1], sys.argv[2]
    mlc = client(store)
    exp = get_or_create_experiment("hdiff-concurrent", store)
    run_id = retry_locked(lambda: mlc.create_run(exp, run_name=name)).info.run_id
    for step in range(25):
        log_metrics(mlc, run_id, {"m": step, "n": -step}, step)
        retry_locked(lambda: mlc.log_param(run_id, f"p{step}", step))
    retry_locked(lambda: mlc.set_terminated(run_id))
    print(run_id)
    """
)


def test_two_processes_share_a_fresh_sqlite_store(tmp_path: Path) -> None:
    # no experiment or DB beforehand: both writers race to create and migrate it
    store = f"sqlite:///{tmp_path}/mlflow.db"
    env = {"MLFLOW_DISABLE_TELEMETRY": "true", "PATH": "/usr/bin:/bin"}
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", WRITER, store, f"w{i}"],
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for i in range(2)
    ]
    outs = [p.communicate(timeout=120) for p in procs]
    assert [p.returncode for p in procs] == [0, 0], [err[-2000:] for _, err in outs]
    mlc = client(store)
    assert len(mlc.search_experiments()) == 2  # Default + hdiff-concurrent
    for out, _ in outs:
        run_id = out.strip().splitlines()[-1]
        run = mlc.get_run(run_id)
        assert run.info.status == "FINISHED"
        assert len(run.data.params) == 25
        assert [m.value for m in mlc.get_metric_history(run_id, "m")] == list(range(25))
