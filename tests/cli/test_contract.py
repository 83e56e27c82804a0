"""The error contract of the real CLIs, checked before any work: one ``error:`` line,
exit status 2, nothing created or lost; Ctrl-C as one line, exit 130, within seconds."""

from __future__ import annotations

import os
import signal
import subprocess
import time

import pytest

from hdiff.cli.replay import _default_stop_signals
from tests.cli.conftest import BIN, cli, common
from tests.cli.test_user_errors import _one_line, _runs


def test_a_bad_size_is_refused_before_the_upper_level_trains(trained, tmp_path):
    before = _runs(trained["store"])
    out = cli("hdiff-train", "experiment=smoke", "method=hgpmp", "seed=4",
              "experiment.batch_size=0", *common(trained["root"]))
    line = _one_line(out)
    assert "experiment.batch_size must be an integer >= 1, got 0" in line
    assert _runs(trained["store"]) == before and "training" not in out.stdout


@pytest.mark.parametrize("name", ["hdiff-train", "hdiff-datagen"])
def test_a_file_as_data_dir_names_the_key(tmp_path, name):
    (tmp_path / "afile").write_text("not a folder")
    line = _one_line(cli(name, f"data_dir={tmp_path / 'afile'}", "experiment=smoke"
                         if name == "hdiff-train" else "seed=0",
                         f"tracking_uri=sqlite:///{tmp_path / 'mlflow.db'}",
                         f"runs_dir={tmp_path / 'runs'}"))
    assert f"data_dir={tmp_path / 'afile'} is a file, not a folder" in line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile"]   # nothing created


def test_an_uncreatable_runs_dir_names_the_key(tmp_path):
    line = _one_line(cli("hdiff-train", "experiment=smoke", f"data_dir={tmp_path / 'data'}",
                         f"tracking_uri=sqlite:///{tmp_path / 'mlflow.db'}",
                         "runs_dir=/proc/forbidden"))
    assert "runs_dir=/proc/forbidden cannot be created" in line
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("bad", ["method=hgmpm", "task=maze2d_umaze,maze2d_tiny"])
def test_an_unknown_group_option_lists_the_options(tmp_path, bad):
    group, _, value = bad.partition("=")
    line = _one_line(cli("hdiff-train", bad, *common(tmp_path)))
    wrong = value.split(",")[-1]
    assert f"{group}={wrong} is not an option of {group}" in line
    assert ("hgpmp" if group == "method" else "maze2d_medium") in line.split("choose one of")[1]


def test_a_corrupt_store_is_one_line_naming_the_file(trained, tmp_path):
    db = tmp_path / "mlflow.db"
    data = (trained["root"] / "mlflow.db").read_bytes()
    db.write_bytes(data[: len(data) // 2])                          # truncated
    for name, args in (("hdiff-train", ["experiment=smoke", "method=diffuser",
                                        f"data_dir={trained['root'] / 'data'}"]),
                       ("hdiff-eval", [f"run={trained['train_run']}"])):
        line = _one_line(cli(name, *args, f"tracking_uri=sqlite:///{db}",
                             f"runs_dir={tmp_path / 'runs'}"))
        assert f"the MLflow store {db} is corrupt" in line and "move it aside" in line
    assert db.read_bytes() == data[: len(data) // 2]                # left as it was


def test_a_failed_look_up_creates_no_store_and_no_folder(tmp_path):
    line = _one_line(cli("hdiff-eval", "run=0123456789abcdef", "runs_dir=runs", cwd=tmp_path))
    assert f"no MLflow store at {tmp_path / 'mlflow.db'}" in line
    assert list(tmp_path.iterdir()) == []


def test_ctrl_c_in_datagen_is_one_line_quickly_and_leaves_no_partial_dataset(tmp_path):
    env = {**os.environ, "MLFLOW_DISABLE_TELEMETRY": "true"}
    # as a terminal's foreground job gets it: a suite started in the background of a
    # non-interactive shell (`make test &`) inherits SIGINT ignored, and so would the CLI
    proc = subprocess.Popen([str(BIN / "hdiff-datagen"), "task=maze2d_umaze",
                             "n_steps=3000000", "workers=2", f"data_dir={tmp_path}"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
                            preexec_fn=_default_stop_signals)
    time.sleep(8.0)                                   # imported, the workers simulating
    assert proc.poll() is None, proc.communicate()
    sent = time.monotonic()
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    assert time.monotonic() - sent < 5.0, "Ctrl-C took too long"
    assert proc.returncode == 130, out + err
    lines = [ln for ln in err.replace("\r", "\n").splitlines()
             if ln.strip() and "%|" not in ln]                    # less the progress bar
    assert lines == ["interrupted (Ctrl-C); what was saved is kept, nothing half-written"], err
    assert "Traceback" not in err
    assert not list(tmp_path.rglob("*.arrow")) and not list(tmp_path.glob(".partial-*"))


def test_training_without_a_terminal_prints_plain_progress_lines(trained):
    out = trained["output"].stdout
    assert "[hdiff] lower maze2d_umaze/diffuser s0: training 6 steps, " in out
    assert "[hdiff] lower maze2d_umaze/diffuser s0: done, step 6/6 in " in out
