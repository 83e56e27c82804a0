from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import rerun as rr


def _rerun_cli() -> str:
    exe = Path(sys.executable).parent / "rerun"
    found = str(exe) if exe.exists() else shutil.which("rerun")
    if found is None:
        pytest.skip("rerun CLI not installed")
    return found


def test_plot_plans_writes_png(task, correct_plans, tmp_path):
    out = task.plot_plans(correct_plans, tmp_path / "sub" / "kuka.png", max_plans=2)
    assert out.exists() and out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(ValueError, match="no trajectories"):
        task.plot_plans({k: v[:0] if isinstance(v, np.ndarray) and v.ndim else v
                         for k, v in correct_plans.items()}, tmp_path / "x.png")


def test_log_rerun_records_expected_entities(task, correct_plans, tmp_path):
    plans = {k: v[:1] if isinstance(v, np.ndarray) and v.ndim and len(v) == 4 else v
             for k, v in correct_plans.items()}
    rec = rr.RecordingStream("hdiff_kuka_test")
    path = tmp_path / "kuka.rrd"
    rec.save(path)
    task.log_rerun(plans, rec)
    rec.flush()
    rec.disconnect()
    cli = _rerun_cli()
    subprocess.run([cli, "rrd", "verify", str(path)], check=True, capture_output=True)
    listing = subprocess.run([cli, "rrd", "print", str(path)], check=True,
                             capture_output=True, text=True).stdout
    expected = {"/world/plan_0/arm/link_7": ["Asset3D:blob", "Transform3D:mat3x3"],
                "/world/plan_0/arm/link_0": ["Asset3D:blob"],
                "/world/plan_0/arm/skeleton": ["LineStrips3D:strips"],
                "/world/plan_0/blocks": ["Boxes3D:centers", "Boxes3D:quaternions"],
                "/world/plan_0/ee_path": ["LineStrips3D:strips"],
                "/flags/plan_0": ["Scalars:scalars"]}
    for entity, columns in expected.items():
        lines = [ln for ln in listing.splitlines() if f"- {entity} -" in ln]
        assert lines, entity
        for col in columns:
            assert any(col in ln for ln in lines), (entity, col)
    steps = sum(int(ln.split(" with ")[1].split()[0]) for ln in listing.splitlines()
                if "- /flags/plan_0 -" in ln)
    assert steps == 128
