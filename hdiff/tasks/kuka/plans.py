"""Plans: flags, block motion, success and roughness of joint trajectories (KUKA).

Success (paper Sec. V-C): with t_g the first 0→1 flag step and t_r the first 1→0 step
after it, a plan grasps if ‖ee(t_g) − g‖ < ``grasp_tol`` (g: ``grasp_gap`` above the
grasp block's top face) and places if ‖ee(t_r) − p‖ < ``place_tol`` (p: where the tool is
when the held block hovers ``grasp_gap`` above the release block); success = both.
Average roughness AR = mean_t ‖q_{t+1} − q_t‖ (joint space, rad), averaged over plans.
"""

from __future__ import annotations

import numpy as np
import torch
from scipy.spatial.transform import Rotation

from hdiff.tasks.kuka.keys import contact_times
from hdiff.tasks.kuka.kinematics import TOOL_OFFSET, ee_position_np, link_poses
from hdiff.tasks.kuka.scene import Scene, is_on_top

#: defaults of ``eval`` in conf/task/kuka_stack.yaml (used when a plans dict lacks them)
GRASP_TOL = 0.025
PLACE_TOL = 0.025
GRASP_GAP = 0.01


def roughness(joints: np.ndarray) -> float:
    """AR of joints (B, H, 7): mean over plans and steps of ‖q_{t+1} − q_t‖₂."""
    joints = np.asarray(joints, dtype=np.float64)
    return float(np.linalg.norm(np.diff(joints, axis=1), axis=-1).mean())


def flags_from_times(grasp_t: np.ndarray, release_t: np.ndarray, horizon: int) -> np.ndarray:
    """Flags (B, H) that are 1 on [grasp_t, release_t)."""
    t = np.arange(horizon)[None]
    return ((t >= np.asarray(grasp_t)[:, None]) & (t < np.asarray(release_t)[:, None])
            ).astype(np.float32)


def block_motion(joints: np.ndarray, flags: np.ndarray, blocks: np.ndarray,
                 grasp_block: np.ndarray) -> np.ndarray:
    """Kinematic block poses (B, H, nb, 7): the grasp block rides rigidly on link 7 from
    t_g to t_r (the pose it had at t_g relative to the link), then stays where released;
    all other blocks stay put.  Used for pictures, not for success."""
    b, horizon = joints.shape[:2]
    with torch.no_grad():
        poses = link_poses(torch.as_tensor(np.asarray(joints, np.float64)))[..., -1, :, :]
    poses = poses.numpy()
    out = np.repeat(np.asarray(blocks, np.float64)[:, None], horizon, axis=1)
    tg, tr, _ = contact_times(flags)
    for i in range(b):
        if tg[i] < 0:
            continue
        end = tr[i] if tr[i] >= 0 else horizon
        k = int(grasp_block[i])
        link_g = poses[i, tg[i]]
        rel_rot = Rotation.from_matrix(link_g[:3, :3]).inv() * Rotation.from_quat(blocks[i, k, 3:])
        rel_pos = link_g[:3, :3].T @ (blocks[i, k, :3] - link_g[:3, 3])
        for t in range(tg[i], horizon):
            link = poses[i, min(t, end - 1)]
            out[i, t, k, :3] = link[:3, 3] + link[:3, :3] @ rel_pos
            out[i, t, k, 3:] = (Rotation.from_matrix(link[:3, :3]) * rel_rot).as_quat()
    return out


def evaluate(joints: np.ndarray, flags: np.ndarray, grasp_point: np.ndarray,
             place_point: np.ndarray, grasp_tol: float, place_tol: float
             ) -> dict[str, np.ndarray]:
    """Per-plan ``ee`` (B,H,3), ``grasp_t``/``release_t`` (-1 if absent), ``grasp_ok``,
    ``place_ok``, ``success`` (B,) bool."""
    ee = ee_position_np(joints, TOOL_OFFSET)
    tg, tr, found = contact_times(flags)
    idx = np.arange(len(joints))
    d_g = np.linalg.norm(ee[idx, np.maximum(tg, 0)] - grasp_point, axis=-1)
    d_p = np.linalg.norm(ee[idx, np.maximum(tr, 0)] - place_point, axis=-1)
    grasp_ok = (tg >= 0) & (d_g < grasp_tol)
    place_ok = found & (d_p < place_tol)
    return {"ee": ee.astype(np.float32), "grasp_t": tg, "release_t": tr, "grasp_ok": grasp_ok,
            "place_ok": place_ok, "success": grasp_ok & place_ok,
            "grasp_dist": d_g.astype(np.float32), "place_dist": d_p.astype(np.float32)}


def execute_plans(plans: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Run each plan in pybullet (:meth:`Scene.execute`: position control, attachment of
    its grasp block when the flag rises within ``grasp_tol`` of the block's grasp point,
    then settling; ``dt``, ``substeps``, ``settle_steps`` in ``plans`` set the physics).
    Returns (B,) bool arrays ``executed_grasped`` (the block was attached) and
    ``executed_success`` (the grasp block ends on the release block)."""
    blocks = np.asarray(plans["blocks"], np.float64)
    scene = Scene(float(plans.get("dt", 0.05)), int(plans.get("substeps", 8)),
                  int(plans.get("settle_steps", 60)))
    tol = float(plans.get("grasp_tol", GRASP_TOL))
    gap = float(plans.get("grasp_gap", GRASP_GAP))
    try:
        grasped = np.zeros(len(blocks), dtype=bool)
        success = np.zeros(len(blocks), dtype=bool)
        for i in range(len(blocks)):
            g, r = int(plans["grasp_block"][i]), int(plans["release_block"][i])
            res = scene.execute(np.asarray(plans["joints"][i], np.float64), plans["flags"][i],
                                g, blocks[i], tol, gap)
            grasped[i] = res.grasped
            success[i] = bool(is_on_top(res.final_poses[g], res.final_poses[r]))
        return {"executed_grasped": grasped, "executed_success": success}
    finally:
        scene.close()
