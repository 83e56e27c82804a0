"""Rerun recordings (``.rrd`` files): open, log plans and denoising chains, read back.

Use a recording as a context manager so the file is complete when the block ends::

    with open_recording("hdiff", "out/rollouts.rrd") as rec:
        log_denoising_chain(rec, "plans/chain", chain)

Leaving the block flushes the stream and finalises the file (footer included); outside a
``with`` call :func:`close_recording`.

Timeline convention: ``diffusion_step`` counts reverse steps done, so sequence 0 is the
prior sample ``tau^N`` and sequence N the plan ``tau^0``; playing the timeline forward
shows the prior collapse onto the plan (paper Fig. 6).
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import rerun as rr
from rerun.chunk import RrdReader

DIFFUSION_TIMELINE = "diffusion_step"


def rerun_executable() -> str:
    """The ``rerun`` CLI next to this Python (the venv's), else the one on ``PATH``."""
    local = Path(sys.executable).parent / "rerun"
    if local.is_file():
        return str(local)
    found = shutil.which("rerun")
    if found is None:
        raise FileNotFoundError(
            "the rerun CLI is missing; install rerun-sdk (pip install 'rerun-sdk>=0.41,<0.42')"
        )
    return found


def open_recording(app_id: str, path: str | Path) -> rr.RecordingStream:
    """A new recording stream for ``app_id`` that writes to the file ``path`` (.rrd)."""
    path = Path(path)
    if path.suffix != ".rrd":
        raise ValueError(f"recording path must end in .rrd, got {path}")
    path.parent.mkdir(parents=True, exist_ok=True)
    rec = rr.RecordingStream(app_id)
    rec.save(path)
    return rec


def close_recording(rec: rr.RecordingStream) -> None:
    """Flush ``rec`` and close its file so the ``.rrd`` is complete."""
    rec.flush()
    rec.disconnect()


def _as_points(array: object, name: str) -> np.ndarray:
    arr = np.asarray(array.detach().cpu() if hasattr(array, "detach") else array, np.float32)
    if arr.shape[-1] not in (2, 3):
        raise ValueError(f"{name} must end in 2 (xy) or 3 (xyz) coordinates, got {arr.shape}")
    return arr


def _strips(points: np.ndarray, **kwargs) -> rr.LineStrips2D | rr.LineStrips3D:
    cls = rr.LineStrips2D if points.shape[-1] == 2 else rr.LineStrips3D
    return cls(list(points), **kwargs)


def log_plans(
    rec: rr.RecordingStream,
    entity: str,
    plans: object,
    colors: object | None = None,
    radius: float | None = None,
    static: bool = True,
) -> None:
    """Log plans ``(B, H, 2|3)`` as ``B`` line strips at ``entity``."""
    pts = _as_points(plans, "plans")
    if pts.ndim != 3:
        raise ValueError(f"plans must have shape (B, H, 2|3), got {pts.shape}")
    rec.log(entity, _strips(pts, colors=colors, radii=radius), static=static)


def log_denoising_chain(
    rec: rr.RecordingStream,
    entity: str,
    chain: object,
    steps: Sequence[int] | None = None,
    colors: object | None = None,
    radius: float | None = None,
    timeline: str = DIFFUSION_TIMELINE,
) -> None:
    """Log ``chain`` ``(S, B, H, 2|3)`` as line strips, entry ``i`` at ``timeline = steps[i]``.

    ``chain[0]`` is the prior sample and ``chain[-1]`` the plan; ``steps`` defaults to
    ``0..S-1`` (pass the kept indices when the chain was subsampled). The timeline is reset
    afterwards so later logs are not stamped with the last step.
    """
    pts = _as_points(chain, "chain")
    if pts.ndim != 4:
        raise ValueError(f"chain must have shape (n_steps + 1, B, H, 2|3), got {pts.shape}")
    steps = list(range(len(pts))) if steps is None else [int(s) for s in steps]
    if len(steps) != len(pts):
        raise ValueError(f"steps has {len(steps)} entries but the chain has {len(pts)}")
    for step, frame in zip(steps, pts, strict=True):
        rec.set_time(timeline, sequence=step)
        rec.log(entity, _strips(frame, colors=colors, radii=radius))
    rec.reset_time()


def log_waypoints(
    rec: rr.RecordingStream,
    entity: str,
    mean: object,
    std: object,
    n_sigma: float = 2.0,
    static: bool = True,
) -> None:
    """Key states ``mean`` (..., 2) as points and their ``n_sigma * std`` boxes under
    ``entity/uncertainty`` (2D only; ``std`` broadcasts against ``mean``)."""
    centers = _as_points(mean, "mean")
    if centers.shape[-1] != 2:
        raise ValueError(f"waypoints must be 2D (..., 2), got {centers.shape}; use log_plans")
    centers = centers.reshape(-1, 2)
    half = n_sigma * np.broadcast_to(np.asarray(std, np.float32), np.shape(mean)).reshape(-1, 2)
    rec.log(entity, rr.Points2D(centers), static=static)
    rec.log(f"{entity}/uncertainty", rr.Boxes2D(centers=centers, half_sizes=half), static=static)


def rrd_entities(path: str | Path) -> set[str]:
    """Entity paths (e.g. ``/plans/chain``) logged in the ``.rrd`` file, without ``/__*``."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no recording at {path}; write it with open_recording first")
    return {
        chunk.entity_path
        for chunk in RrdReader(path).stream()
        if not chunk.entity_path.startswith("/__")
    }


def verify_rrd(path: str | Path) -> None:
    """Run ``rerun rrd verify``; ``ValueError`` with its output when the file is invalid."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no recording at {path}; write it with open_recording first")
    proc = subprocess.run(
        [rerun_executable(), "rrd", "verify", str(path)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    if proc.returncode != 0:
        said = [line.strip() for line in (proc.stdout + proc.stderr).splitlines()]
        raise ValueError(
            f"{path} failed `rerun rrd verify` ({'; '.join(s for s in said if s)[-500:]}); "
            "it is truncated or damaged: download or write it again (a recording is "
            "complete once closed)"
        )
