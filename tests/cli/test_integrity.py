"""Damaged files are refused: a model whose bytes changed, a truncated recording."""

from __future__ import annotations

import shutil
import zipfile
from pathlib import Path

import torch

from hdiff.checksums import sha256_file
from hdiff.cli.replay import main as replay
from hdiff.planners import checkpoints
from tests.cli.conftest import cli, common


def _flip_inside_a_weight_tensor(path: Path, n: int = 1024) -> None:
    """XOR ``n`` bytes in the middle of the largest tensor's storage (zip entries of
    ``torch.save`` are stored uncompressed, and their CRC is not checked on load)."""
    with zipfile.ZipFile(path) as zf:
        info = max((i for i in zf.infolist() if "/data/" in i.filename),
                   key=lambda i: i.file_size)
    assert info.file_size > 2 * n
    with open(path, "r+b") as fh:
        fh.seek(info.header_offset + 26)
        name_len, extra_len = (int.from_bytes(fh.read(2), "little") for _ in range(2))
        start = info.header_offset + 30 + name_len + extra_len + info.file_size // 2 - n // 2
        fh.seek(start)
        data = bytes(b ^ 0xFF for b in fh.read(n))
        fh.seek(start)
        fh.write(data)


def test_export_writes_a_checksum_that_load_verifies(trained):
    side = checkpoints.checksum_path(trained["model"])
    assert side.read_text().split() == [sha256_file(trained["model"]),
                                        "planner.pt"]
    checkpoints.load(trained["model"])


def test_a_model_with_flipped_bits_is_refused(trained, tmp_path):
    model = tmp_path / "planner.pt"
    shutil.copy(trained["model"], model)
    shutil.copy(checkpoints.checksum_path(trained["model"]), checkpoints.checksum_path(model))
    original = model.read_bytes()
    _flip_inside_a_weight_tensor(model)
    torch.load(model, weights_only=True)               # torch alone does not notice
    out = cli("hdiff-eval", f"run={model}", "experiment=smoke", "n_tasks=1",
              *common(tmp_path))
    assert out.returncode == 2, out.stderr
    assert out.stderr.startswith(f"error: {model} does not match its checksum")
    assert "download the run's model artifact again or retrain" in out.stderr
    assert model.read_bytes() != original and trained["model"].read_bytes() == original
    assert not (tmp_path / "mlflow.db").exists()       # no evaluation run was made


def test_the_model_artifact_carries_its_checksum(trained, tmp_path):
    from mlflow import MlflowClient

    names = {a.path for a in MlflowClient(trained["store"]).list_artifacts(
        trained["train_run"], "model")}
    assert names == {"model/planner.pt", "model/planner.pt.sha256"}


def test_a_truncated_recording_is_refused_even_with_print_only(trained, tmp_path, capsys):
    whole = trained["root"] / "runs" / trained["eval_run"] / "rollouts.rrd"
    cut = tmp_path / "rollouts.rrd"
    cut.write_bytes(whole.read_bytes()[: whole.stat().st_size // 2])
    assert replay([str(cut), "--print-only"]) == 2
    err = capsys.readouterr().err
    assert f"{cut} failed `rerun rrd verify`" in err and "truncated" in err
    assert replay([str(whole), "--print-only"]) == 0


def test_replaying_a_training_run_picks_its_evaluation_run(trained, tmp_path, capsys):
    args = [trained["train_run"], "--tracking-uri", trained["store"], "--dest", str(tmp_path)]
    assert replay([*args, "--print-only"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0] == (f"run {trained['train_run']} is a training run: replaying its "
                      f"evaluation run {trained['eval_run']}")
    assert out[1] == f"recording: {tmp_path / trained['eval_run'] / 'rollouts.rrd'}"


def test_a_truncated_model_without_checksum_is_refused(trained, tmp_path):
    model = tmp_path / "planner.pt"
    model.write_bytes(trained["model"].read_bytes()[:4096])
    out = cli("hdiff-eval", f"run={model}", "experiment=smoke", "n_tasks=1", *common(tmp_path))
    assert out.returncode == 2 and len(out.stderr.strip().splitlines()) == 1, out.stderr
    assert out.stderr.startswith(f"error: {model} is not a readable hdiff model file")


def test_a_corrupt_dataset_is_refused_and_left_for_the_user(trained, tmp_path):
    data = tmp_path / "data"
    shutil.copytree(trained["root"] / "data", data)
    part = sorted(data.rglob("*.arrow"))[0]
    part.write_bytes(part.read_bytes()[:100])
    files = {p: p.read_bytes() for p in data.rglob("*") if p.is_file()}
    out = cli("hdiff-train", "experiment=smoke", "method=diffuser", *common(tmp_path))
    assert out.returncode == 2 and len(out.stderr.strip().splitlines()) == 1, out.stderr
    assert "is corrupt" in out.stderr and "hdiff-datagen" in out.stderr
    assert {p: p.read_bytes() for p in data.rglob("*") if p.is_file()} == files
    assert not (tmp_path / "runs").exists()
