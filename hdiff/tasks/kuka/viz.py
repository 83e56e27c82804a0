"""Pictures of KUKA plans: a matplotlib snapshot sheet and a Rerun recording.

The arm is drawn from the differentiable FK (:mod:`kinematics`): in matplotlib as the
polyline of link-frame origins; in Rerun as the URDF's link meshes (``meshes/link_k.stl``,
logged once per plan) posed per step by ``Transform3D``, plus the same polyline.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402

from hdiff.tasks.kuka.keys import contact_times  # noqa: E402
from hdiff.tasks.kuka.kinematics import URDF_PATH, link_origins_np, link_poses  # noqa: E402
from hdiff.tasks.kuka.plans import block_motion  # noqa: E402
from hdiff.tasks.kuka.scene import BLOCK_SIZE  # noqa: E402

BLOCK_COLORS = ("tab:red", "tab:green", "tab:blue", "tab:orange", "tab:purple", "tab:brown")
_RGB = ((214, 39, 40), (44, 160, 44), (31, 119, 180), (255, 127, 14), (148, 103, 189),
        (140, 86, 75))
#: spacing of plans side by side in a Rerun scene (metres)
PLAN_SPACING = 2.0


def _frames(plans: dict[str, np.ndarray], i: int) -> list[tuple[str, int]]:
    tg, tr, _ = contact_times(plans["flags"][i:i + 1])
    out = [("initial", 0)]
    if tg[0] >= 0:
        out.append((f"grasp t={tg[0]}", int(tg[0])))
    if tr[0] >= 0:
        out.append((f"release t={tr[0]}", int(tr[0])))
    return out


def draw_scene(ax, arm: np.ndarray, ee_path: np.ndarray, blocks: np.ndarray, grasp: int,
               release: int, title: str, labelsize: int = 6) -> None:
    """One 3-D panel: the arm polyline (link origins), the tool path and the blocks (grasp
    block o, release block s, others ^) in the workspace box."""
    ax.plot(*np.asarray(arm).T, "-o", color="0.3", lw=2.5, ms=3)
    ax.plot(*np.asarray(ee_path).T, color="tab:cyan", lw=1.2)
    for k, block in enumerate(np.asarray(blocks)):
        mark = "o" if k == grasp else ("s" if k == release else "^")
        ax.scatter(*block[:3], color=BLOCK_COLORS[k % len(BLOCK_COLORS)], marker=mark, s=50,
                   depthshade=False)
    ax.set_xlim(-0.8, 0.8)
    ax.set_ylim(-0.8, 0.8)
    ax.set_zlim(0.0, 0.9)
    ax.set_box_aspect((1.6, 1.6, 0.9))
    ax.tick_params(labelsize=labelsize)
    ax.set_title(title, fontsize=8)


def plot_plans(plans: dict[str, np.ndarray], path: Path, max_plans: int = 8) -> Path:
    """One row per plan (initial, grasp, release frames): arm polyline, blocks (grasp block
    circled, release block squared), the tool path; title marks success."""
    n = min(max_plans, len(plans["joints"]))
    if n == 0:
        raise ValueError("plans hold no trajectories; pass a plans dict from make_plans")
    motion = block_motion(plans["joints"][:n], plans["flags"][:n], plans["blocks"][:n],
                          plans["grasp_block"][:n])
    fig = plt.figure(figsize=(10.5, 3.3 * n))
    for i in range(n):
        origins = link_origins_np(plans["joints"][i])
        ee = origins[:, -1]
        frames = _frames(plans, i)
        for c, (label, t) in enumerate(frames):
            ax = fig.add_subplot(n, 3, 3 * i + c + 1, projection="3d")
            verdict = "" if "success" not in plans else (
                " (ok)" if plans["success"][i] else " (fail)")
            draw_scene(ax, origins[t], ee[: t + 1], motion[i, t], int(plans["grasp_block"][i]),
                       int(plans["release_block"][i]), f"plan {i} {label}{verdict}")
    return save_png(fig, path)


def save_png(fig, path: Path) -> Path:
    """Lay out, write ``path`` (its folder created) at 90 dpi, close the figure."""
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def log_rerun(plans: dict[str, np.ndarray], recording: Any) -> None:
    """Log every plan under ``world/plan_<i>`` (placed ``PLAN_SPACING`` apart along x) on
    the ``step`` timeline: link meshes with per-step transforms, the arm polyline, blocks
    as boxes (riding on the tool while held), the tool path, and ``flags/plan_<i>``."""
    joints = np.asarray(plans["joints"], np.float64)
    motion = block_motion(joints, plans["flags"], plans["blocks"], plans["grasp_block"])
    log_arm_and_blocks(recording, joints, motion, np.asarray(plans["flags"]))


def log_arm_and_blocks(recording: Any, joints: np.ndarray, block_poses: np.ndarray,
                       flags: np.ndarray, prefix: str = "plan") -> None:
    """Log B motions — joints (B, T, 7), block poses (B, T, nb, 7), flags (B, T) — under
    ``world/<prefix>_<i>`` and ``flags/<prefix>_<i>`` on the ``step`` timeline."""
    import rerun as rr

    joints = np.asarray(joints, np.float64)
    b, horizon = joints.shape[:2]
    with torch.no_grad():
        poses = link_poses(torch.as_tensor(joints)).numpy()
    origins = link_origins_np(joints)
    half = [BLOCK_SIZE / 2] * 3
    recording.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    for i in range(b):
        root = f"world/{prefix}_{i}"
        recording.log(root, rr.Transform3D(translation=[PLAN_SPACING * i, 0.0, 0.0]),
                      static=True)
        for k in range(poses.shape[2]):
            recording.log(f"{root}/arm/link_{k}",
                          rr.Asset3D(path=URDF_PATH.parent / "meshes" / f"link_{k}.stl",
                                     albedo_factor=(235, 120, 30) if k else (120, 120, 120)),
                          static=True)
        recording.log(f"{root}/ee_path", rr.LineStrips3D([origins[i, :, -1]],
                                                         colors=[(0, 190, 220)]), static=True)
        for t in range(horizon):
            recording.set_time("step", sequence=t)
            for k in range(poses.shape[2]):
                recording.log(f"{root}/arm/link_{k}",
                              rr.Transform3D(translation=poses[i, t, k, :3, 3],
                                             mat3x3=poses[i, t, k, :3, :3]))
            recording.log(f"{root}/arm/skeleton", rr.LineStrips3D([origins[i, t]],
                                                                  colors=[(60, 60, 60)]))
            recording.log(f"{root}/blocks", rr.Boxes3D(
                centers=block_poses[i, t, :, :3], half_sizes=[half] * block_poses.shape[2],
                quaternions=[rr.Quaternion(xyzw=q) for q in block_poses[i, t, :, 3:]],
                colors=[_RGB[k % len(_RGB)] for k in range(block_poses.shape[2])],
                fill_mode=rr.components.FillMode.Solid))
            recording.log(f"flags/{prefix}_{i}", rr.Scalars(float(flags[i, t])))
