"""Pictures of staged tower executions: a snapshot sheet and the whole run in Rerun.

Both draw what pybullet executed (joints and block poses read back at every step), not
the plans: an episode's S stages are laid end to end on one ``step`` timeline
(stage s at steps s·H … (s+1)·H − 1), so a recording replays the tower being built,
dropped blocks and knocked towers included.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from hdiff.tasks.kuka.kinematics import link_origins_np  # noqa: E402
from hdiff.tasks.kuka.viz import draw_scene, log_arm_and_blocks, save_png  # noqa: E402


def _title(plans: dict[str, np.ndarray], e: int, s: int) -> str:
    kind = str(np.asarray(plans["kind_names"])[int(plans["kind"][e])])
    top, bottom = (int(v) for v in plans["pairs"][e, s])
    made = "made" if bool(plans["made"][e, s]) else "missed"
    return f"ep {e} {kind}\nstage {s + 1}: {top} on {bottom} ({made})"


def plot_episodes(plans: dict[str, np.ndarray], path: Path, max_episodes: int = 2) -> Path:
    """One row per recorded episode, one panel per stage: the arm at the stage's last
    executed step, the executed tool path and the settled blocks (grasp block o, release
    block s)."""
    e_n, s_n = np.asarray(plans["recorded_joints"]).shape[:2]
    rows = min(e_n, max_episodes)
    fig = plt.figure(figsize=(3.2 * s_n, 3.0 * rows))
    for e in range(rows):
        for s in range(s_n):
            ax = fig.add_subplot(rows, s_n, e * s_n + s + 1, projection="3d")
            q = np.asarray(plans["recorded_joints"][e, s], np.float64)
            origins = link_origins_np(q)
            draw_scene(ax, origins[-1], origins[:, -1], plans["final_poses"][e, s],
                       int(plans["pairs"][e, s, 0]), int(plans["pairs"][e, s, 1]),
                       _title(plans, e, s))
    return save_png(fig, path)


def log_episodes(plans: dict[str, np.ndarray], recording: Any) -> None:
    """The recorded episodes' executions under ``world/episode_<i>`` (arm, blocks as
    pybullet moved them, tool path) and ``flags/episode_<i>`` (the executed plan's flag of
    the stage's grasp block), on one ``step`` timeline across stages."""
    joints = np.asarray(plans["recorded_joints"])
    e_n, s_n, horizon = joints.shape[:3]
    poses = np.asarray(plans["recorded_block_poses"])
    flags = np.asarray(plans["flags"])[:e_n]
    log_arm_and_blocks(recording, joints.reshape(e_n, s_n * horizon, 7),
                       poses.reshape(e_n, s_n * horizon, *poses.shape[3:]),
                       flags.reshape(e_n, s_n * horizon), prefix="episode")
