"""Every console script of the installed package exists and prints --help."""

import subprocess
import sys
from importlib.metadata import distribution
from pathlib import Path

import pytest

SCRIPTS = [ep.name for ep in distribution("hdiff").entry_points if ep.group == "console_scripts"]


@pytest.mark.parametrize("name", sorted(SCRIPTS))
def test_help(name):
    exe = Path(sys.executable).parent / name
    out = subprocess.run([str(exe), "--help"], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "usage" in out.stdout.lower() or "powered by hydra" in out.stdout.lower()


def test_demo_writes_plot(tmp_path):
    from hdiff.cli.demo import gp_demo

    path = gp_demo(tmp_path, horizon=32, n_samples=4)
    assert path.exists() and path.stat().st_size > 10_000


def test_datagen_refuses_a_non_positive_size(tmp_path):
    exe = Path(sys.executable).parent / "hdiff-datagen"
    out = subprocess.run([str(exe), "task=maze2d_umaze", "n_steps=0",
                          f"data_dir={tmp_path}"], capture_output=True, text=True, timeout=120)
    assert out.returncode != 0
    assert "n_steps=0 must be >= 1" in out.stderr
    assert not any(tmp_path.iterdir())                   # nothing was generated


def test_demo_prints_absolute_paths(tmp_path, monkeypatch, capsys):
    from hdiff.cli.demo import main

    monkeypatch.chdir(tmp_path)
    main(["--gp-only", "--out", "demo_out"])
    (wrote,) = [line for line in capsys.readouterr().out.splitlines()
                if line.startswith("wrote ")]
    assert wrote == f"wrote {tmp_path / 'demo_out' / 'gp_prior.png'}"


def test_demo_reports_a_bad_output_folder_in_one_line(tmp_path, capsys):
    from hdiff.cli.demo import main

    (tmp_path / "file").write_text("")
    with pytest.raises(SystemExit) as stop:
        main(["--gp-only", "--out", str(tmp_path / "file" / "out")])
    assert stop.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err == f"error: [Errno 20] Not a directory: '{tmp_path / 'file' / 'out'}'"


def test_demo_stage_lines_carry_elapsed_time_and_explain_the_result(tmp_path, capsys):
    import re

    import numpy as np

    from hdiff.cli.demo import explain, main

    main(["--gp-only", "--out", str(tmp_path / "demo_out")])
    first = capsys.readouterr().out.splitlines()[0]
    assert re.fullmatch(r"\[demo +\d+\.\d s\] the GP core: .*", first), first
    np.savez(tmp_path / "plans.npz", success=np.array([True, False, True]))
    explain(tmp_path)
    out = capsys.readouterr().out
    assert "planned 2 of 3 held-out umaze tasks successfully, open loop" in out
    assert "open-loop success (the paper's criterion)" in out
