from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from rerun.chunk import RrdReader

from hdiff.tracking import (
    close_recording,
    log_denoising_chain,
    log_plans,
    log_waypoints,
    open_recording,
    rrd_entities,
    verify_rrd,
)


def _chain_steps(path: Path, entity: str) -> list[int]:
    steps: list[int] = []
    for chunk in RrdReader(path).stream():
        if chunk.entity_path == entity:
            steps += chunk.to_record_batch().column("diffusion_step").to_pylist()
    return sorted(steps)


def test_recording_round_trip_has_entities_and_timeline(tmp_path: Path) -> None:
    path = tmp_path / "sub" / "rollouts.rrd"
    rng = np.random.default_rng(0)
    with open_recording("hdiff-test", path) as rec:
        log_plans(rec, "maze/plans", rng.normal(size=(3, 16, 2)))
        log_denoising_chain(rec, "maze/chain", rng.normal(size=(5, 3, 16, 2)))
        log_denoising_chain(rec, "arm/chain", rng.normal(size=(3, 1, 8, 3)), steps=[0, 32, 64])
        log_waypoints(rec, "maze/waypoints", rng.normal(size=(3, 4, 2)), 0.1)
    verify_rrd(path)
    assert rrd_entities(path) == {
        "/maze/plans",
        "/maze/chain",
        "/arm/chain",
        "/maze/waypoints",
        "/maze/waypoints/uncertainty",
    }
    assert _chain_steps(path, "/maze/chain") == [0, 1, 2, 3, 4]
    assert _chain_steps(path, "/arm/chain") == [0, 32, 64]
    # after the chain the timeline was reset: the waypoints are static, not at step 64
    assert all(c.is_static for c in RrdReader(path).stream() if c.entity_path == "/maze/waypoints")


def test_close_recording_completes_the_file(tmp_path: Path) -> None:
    path = tmp_path / "a.rrd"
    rec = open_recording("hdiff-test", path)
    log_plans(rec, "plans", np.zeros((2, 4, 3)), static=False)
    close_recording(rec)
    assert RrdReader(path).store() is not None  # the footer/manifest is written
    assert rrd_entities(path) == {"/plans"}


def test_truncated_file_fails_verification(tmp_path: Path) -> None:
    path = tmp_path / "a.rrd"
    with open_recording("hdiff-test", path) as rec:
        log_denoising_chain(rec, "chain", np.ones((20, 4, 32, 2)))
    bad = tmp_path / "bad.rrd"
    bad.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    with pytest.raises(ValueError, match="rrd verify"):
        verify_rrd(bad)


def test_bad_inputs_raise(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=".rrd"):
        open_recording("x", tmp_path / "a.txt")
    with open_recording("x", tmp_path / "a.rrd") as rec:
        with pytest.raises(ValueError, match=r"\(n_steps \+ 1, B, H, 2\|3\)"):
            log_denoising_chain(rec, "c", np.zeros((4, 16, 2)))
        with pytest.raises(ValueError, match="2 \\(xy\\) or 3"):
            log_plans(rec, "p", np.zeros((1, 4, 5)))
        with pytest.raises(ValueError, match="steps has 2 entries"):
            log_denoising_chain(rec, "c", np.zeros((3, 1, 4, 2)), steps=[0, 1])
    with pytest.raises(FileNotFoundError, match="no recording"):
        rrd_entities(tmp_path / "missing.rrd")
