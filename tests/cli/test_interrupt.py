"""``hdiff-train`` stopped by Ctrl-C or SIGKILL, then continued with ``resume=true``."""

from __future__ import annotations

import os
import re
import shlex
import signal
import subprocess
import time

from tests.cli.conftest import BIN, cli, common

#: long enough that the signal, sent 1 s after the first checkpoint (step 10), lands before
#: the end on a fast machine too (60 steps once finished in 1 s, and the signal was lost)
STEPS = 400


def _loss(store: str, run_id: str) -> dict[int, float]:
    from mlflow import MlflowClient

    history = MlflowClient(store).get_metric_history(run_id, "train/loss")
    steps = [m.step for m in history]
    assert len(steps) == len(set(steps)), "a step was logged twice"
    return {m.step: m.value for m in history}


def _train_and_stop(trained, tmp_path, sig: int) -> tuple[list[str], str]:
    """Start a smoke training, send ``sig`` once its first checkpoint exists; its
    overrides and its output."""
    args = ["experiment=smoke", "method=diffuser", "seed=9", f"experiment.steps={STEPS}",
            "experiment.checkpoint_every=10", "experiment.eval.every=0",
            "experiment.eval.final_tasks=0", "progress_bar=false",
            f"data_dir={trained['root'] / 'data'}",
            *[a for a in common(tmp_path) if not a.startswith("data_dir")]]
    env = {**os.environ, "MLFLOW_DISABLE_TELEMETRY": "true"}
    proc = subprocess.Popen([str(BIN / "hdiff-train"), *args], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, env=env)
    deadline = time.monotonic() + 300
    while not list(tmp_path.glob("runs/*/checkpoints/last.ckpt")):
        assert proc.poll() is None and time.monotonic() < deadline, proc.stdout.read()
        time.sleep(0.2)
    time.sleep(1.0)                                   # somewhere past the first checkpoint
    proc.send_signal(sig)
    out = proc.communicate(timeout=120)[0]
    assert proc.returncode == (130 if sig == signal.SIGINT else -sig), out
    return args, out


def _resume_and_check(command: list[str], tmp_path) -> None:
    (ckpt,) = tmp_path.glob("runs/*/checkpoints/last.ckpt")
    run_id = ckpt.parent.parent.name
    store = f"sqlite:///{tmp_path / 'mlflow.db'}"
    before = _loss(store, run_id)
    resumed = cli(command[0], *command[1:])
    assert resumed.returncode == 0, resumed.stdout[-3000:] + resumed.stderr[-3000:]
    assert f"resuming lower run {run_id}" in resumed.stdout
    after = _loss(store, run_id)
    assert sorted(after) == list(range(STEPS))        # every step once, at its own index
    assert all(after[s] == v for s, v in before.items())   # what was logged stays


def _status(tmp_path, run_id: str) -> str:
    from mlflow import MlflowClient

    return MlflowClient(f"sqlite:///{tmp_path / 'mlflow.db'}").get_run(run_id).info.status


def test_ctrl_c_then_the_printed_resume_command(trained, tmp_path):
    _, out = _train_and_stop(trained, tmp_path, signal.SIGINT)
    (ckpt,) = tmp_path.glob("runs/*/checkpoints/last.ckpt")
    run_id = ckpt.parent.parent.name
    assert _status(tmp_path, run_id) == "KILLED"             # stopped, resumable: not FAILED
    assert "interrupted (Ctrl-C); what was saved is kept, nothing half-written" in out
    assert "Traceback" not in out
    stop = int(re.search(r"interrupted at step (\d+); saved (\S+)", out).group(1))
    assert f"saved {ckpt}" in out and 0 < stop < STEPS
    assert "Ctrl-C: stopping after this step" in out
    command = shlex.split(re.search(r"resume with: (.+)", out).group(1))
    assert command[0] == "hdiff-train" and command[-1] == "resume=true"
    _resume_and_check(command, tmp_path)
    assert _status(tmp_path, run_id) == "FINISHED"


def test_sigkill_then_resume(trained, tmp_path):
    args, _ = _train_and_stop(trained, tmp_path, signal.SIGKILL)
    _resume_and_check(["hdiff-train", *args, "resume=true"], tmp_path)
