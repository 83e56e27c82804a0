"""On-disk KUKA dataset: one ``demos.npz`` plus ``meta.json`` under ``<data_dir>/<name>/``.

``demos.npz`` (N demos, horizon H, nb blocks):

=================  =================  ==============================================
array              shape / dtype      meaning
=================  =================  ==============================================
``joints``         (N, H, 7) f32      commanded joint positions (rad)
``block_poses``    (N, H, nb, 7) f32  block xyz + quaternion xyzw per step (replay)
``flags``          (N, H, nb) u8      contact flag per block (1 = held)
``grasp_block``    (N,) i64           index of the moved block
``release_block``  (N,) i64           index of the block it is stacked on
``grasp_t``        (N,) i64           first 0→1 flag step (a timing-bin step)
``release_t``      (N,) i64           first 1→0 flag step (a timing-bin step)
``final_poses``    (N, nb, 7) f32     block poses after the replay settled
``attempt``        (N,) i64           generator attempt index (rng = [seed, attempt])
=================  =================  ==============================================

``meta.json`` records the format, task name, seed, generator config, acceptance counts,
package versions and the sha256 of ``demos.npz``, which is verified on every load.
"""

from __future__ import annotations

import json
import platform
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from hdiff.checksums import sha256_file
from hdiff.tasks.workers import staged

FORMAT = "hdiff-kuka-npz-v1"
ARRAYS = ("joints", "block_poses", "flags", "grasp_block", "release_block", "grasp_t",
          "release_t", "final_poses", "attempt")


def versions() -> dict[str, str]:
    out = {"python": platform.python_version()}
    for pkg in ("numpy", "pybullet", "torch"):
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            out[pkg] = "missing"
    return out


def write(path: Path, arrays: dict[str, np.ndarray], meta: dict[str, Any]) -> Path:
    """Write ``arrays`` and ``meta`` (plus format, checksum, versions) into folder ``path``,
    whole or not at all (:func:`~hdiff.tasks.workers.staged`)."""
    missing = set(ARRAYS) - set(arrays)
    if missing:
        raise ValueError(f"dataset arrays {sorted(missing)} missing; pass all of {ARRAYS}")
    path = Path(path)
    with staged(path.parent, path.name) as root:
        tmp = root / path.name
        tmp.mkdir(parents=True)
        npz = tmp / "demos.npz"
        np.savez(npz, **{k: arrays[k] for k in ARRAYS})
        meta = {**meta, "format": FORMAT, "sha256": sha256_file(npz), "versions": versions()}
        (tmp / "meta.json").write_text(json.dumps(meta, indent=2, sort_keys=True))
    return path


def read(path: Path, name: str, command: str) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Load and verify the dataset in ``path``; errors name ``command`` to rebuild it."""
    npz, meta_file = path / "demos.npz", path / "meta.json"
    if not npz.exists() or not meta_file.exists():
        raise FileNotFoundError(f"no KUKA dataset at {path} (need demos.npz and meta.json); "
                                f"build it with: {command}")
    try:
        meta = json.loads(meta_file.read_text())
    except json.JSONDecodeError as err:
        raise ValueError(f"{meta_file} is not valid JSON ({err}); rebuild with: {command}"
                         ) from err
    if meta.get("format") != FORMAT or meta.get("task") != name:
        raise ValueError(f"{path} holds format {meta.get('format')!r} for task "
                         f"{meta.get('task')!r}, expected {FORMAT!r} for {name!r}; point "
                         f"data_dir elsewhere or rebuild with: {command}")
    if sha256_file(npz) != meta.get("sha256"):
        raise ValueError(f"{npz} does not match the sha256 in meta.json (corrupt or edited); "
                         f"rebuild with: {command}")
    with np.load(npz) as z:
        arrays = {k: z[k] for k in ARRAYS}
    return arrays, meta
