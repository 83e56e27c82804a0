from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest

from hdiff.cli.replay import main
from hdiff.tracking import client, get_or_create_experiment, log_plans, open_recording


@pytest.fixture(scope="module")
def rrd(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("rrd") / "rollouts.rrd"
    with open_recording("hdiff-test", path) as rec:
        log_plans(rec, "maze/plans", np.zeros((2, 8, 2)))
    return path


@pytest.fixture(scope="module")
def run_with_recording(store: str, rrd: Path) -> str:
    mlc = client(store)
    run_id = mlc.create_run(get_or_create_experiment("hdiff-replay", store)).info.run_id
    mlc.log_artifact(run_id, str(rrd))
    return run_id


def test_help_works() -> None:
    proc = subprocess.run(
        [Path(sys.executable).parent / "hdiff-replay", "--help"], capture_output=True, text=True
    )
    assert proc.returncode == 0
    assert "--web" in proc.stdout and "--tracking-uri" in proc.stdout


def test_print_only_native_and_web(rrd: Path, capsys) -> None:
    assert main([str(rrd), "--print-only"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0] == f"recording: {rrd}"
    assert out[1].endswith(f"rerun {rrd} --bind 127.0.0.1")
    assert main([str(rrd), "--print-only", "--web", "--port", "9191"]) == 0
    cmd = capsys.readouterr().out.splitlines()[1]
    assert cmd.endswith(
        f"rerun {rrd} --bind 127.0.0.1 --web-viewer --web-viewer-port 9191 --port 9876"
    )


def test_run_id_downloads_the_artifact(store, run_with_recording, rrd, tmp_path, capsys) -> None:
    args = [run_with_recording, "--tracking-uri", store, "--dest", str(tmp_path), "--print-only"]
    assert main(args) == 0
    got = tmp_path / run_with_recording / "rollouts.rrd"
    assert capsys.readouterr().out.splitlines()[0] == f"recording: {got}"
    assert got.read_bytes() == rrd.read_bytes()


def test_clear_errors(store, run_with_recording, tmp_path, capsys) -> None:
    assert main([str(tmp_path / "missing.rrd"), "--print-only"]) == 2
    assert "no recording at" in capsys.readouterr().err
    assert main(["0" * 32, "--tracking-uri", store, "--print-only"]) == 2
    assert f"no MLflow run '{'0' * 32}'" in capsys.readouterr().err
    bad = [run_with_recording, "--tracking-uri", store, "--artifact", "x.rrd", "--print-only"]
    assert main(bad + ["--dest", str(tmp_path)]) == 2
    assert "has no artifact 'x.rrd'" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main([str(tmp_path / "a.rrd"), "--port", "70000"])


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_web_viewer_serves_the_recording_on_loopback(rrd: Path) -> None:
    port, grpc = _free_port(), _free_port()
    cmd = [sys.executable, "-m", "hdiff.cli.replay", str(rrd), "--web"]
    proc = subprocess.Popen(
        [*cmd, "--port", str(port), "--grpc-port", str(grpc)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    try:
        status = None
        deadline = time.monotonic() + 30
        while status is None and time.monotonic() < deadline and proc.poll() is None:
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=2) as resp:
                    status = resp.status
            except OSError:
                time.sleep(0.3)
        assert status == 200
    finally:
        os.killpg(proc.pid, signal.SIGTERM)
        proc.wait(timeout=10)


def test_unreachable_server_is_a_clear_error(monkeypatch, capsys) -> None:
    monkeypatch.setenv("MLFLOW_HTTP_REQUEST_MAX_RETRIES", "0")
    uri = f"http://127.0.0.1:{_free_port()}"
    assert main(["0123abcd", "--tracking-uri", uri, "--print-only"]) == 2
    assert f"cannot read run '0123abcd' from the MLflow store {uri}" in capsys.readouterr().err


def _bindable(port: int) -> bool:
    with socket.socket() as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_web_viewer_stops_its_server_on_a_signal(rrd: Path, sig: int) -> None:
    port, grpc = _free_port(), _free_port()
    # started with the signal blocked, as a parent process can leave it (the full suite
    # did): hdiff-replay must unblock it for itself and its viewer
    proc = subprocess.Popen(
        [sys.executable, "-m", "hdiff.cli.replay", str(rrd), "--web", "--port", str(port),
         "--grpc-port", str(grpc)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        preexec_fn=lambda: signal.pthread_sigmask(signal.SIG_BLOCK, {sig}))
    try:
        deadline = time.monotonic() + 30
        while _bindable(port) and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.3)
        assert not _bindable(port), "the web viewer never listened"
        proc.send_signal(sig)                     # to hdiff-replay only, not its group
        # generous: a loaded CI machine can take long to stop the viewer (hdiff-replay
        # escalates to SIGKILL after 10 s); the assertion is that it stops, not how fast
        assert proc.wait(timeout=90) == (130 if sig == signal.SIGINT else 143)
        deadline = time.monotonic() + 30
        while not (_bindable(port) and _bindable(grpc)) and time.monotonic() < deadline:
            time.sleep(0.2)
        assert _bindable(port) and _bindable(grpc), "the Rerun server outlived hdiff-replay"
    finally:
        if proc.poll() is None:
            proc.kill()


def test_web_viewer_refuses_a_taken_port(rrd: Path, capsys) -> None:
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        assert main([str(rrd), "--web", "--port", str(port), "--grpc-port",
                     str(_free_port())]) == 2
    err = capsys.readouterr().err
    assert f"port {port} on 127.0.0.1 is taken" in err and "--port/--grpc-port" in err
