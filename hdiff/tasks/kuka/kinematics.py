"""Differentiable forward kinematics of the KUKA iiwa, built from the URDF.

Each revolute joint j contributes T_j(q_j) = Trans(xyz_j) · R_rpy(rpy_j) · Rot(axis_j, q_j)
(URDF convention, R_rpy = Rz(yaw) Ry(pitch) Rx(roll)); the pose of link k is the product
T_1 ⋯ T_k.  The end-effector (pybullet link index 6, ``lbr_iiwa_link_7``) carries a tool
point ``tool_offset`` metres along its local z axis: the centre of the flange face.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
import pybullet_data
import torch

#: the robot model used everywhere in the KUKA task
URDF_PATH = Path(pybullet_data.getDataPath()) / "kuka_iiwa" / "model.urdf"
#: pybullet index of the end-effector link (``lbr_iiwa_link_7``)
EE_LINK = 6
#: distance from the link-7 frame to the flange face along its z axis (metres)
TOOL_OFFSET = 0.05


@dataclass(frozen=True)
class Chain:
    """Fixed joint transforms (J, 4, 4), unit axes (J, 3) and limits (J,) of a serial chain."""

    origins: np.ndarray
    axes: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    link_names: tuple[str, ...]


def _rpy_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    cr, sr, cp, sp, cy, sy = (math.cos(roll), math.sin(roll), math.cos(pitch),
                              math.sin(pitch), math.cos(yaw), math.sin(yaw))
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx


@lru_cache(maxsize=4)
def load_chain(urdf: Path = URDF_PATH) -> Chain:
    """Parse the revolute joints of ``urdf`` in file order (the iiwa is a serial chain)."""
    root = ET.parse(urdf).getroot()
    origins, axes, lower, upper, names = [], [], [], [], []
    for joint in root.findall("joint"):
        if joint.get("type") != "revolute":
            continue
        org = joint.find("origin")
        xyz = [float(v) for v in org.get("xyz", "0 0 0").split()]
        rpy = [float(v) for v in org.get("rpy", "0 0 0").split()]
        t = np.eye(4)
        t[:3, :3] = _rpy_matrix(*rpy)
        t[:3, 3] = xyz
        axis = np.array([float(v) for v in joint.find("axis").get("xyz").split()])
        lim = joint.find("limit")
        origins.append(t)
        axes.append(axis / np.linalg.norm(axis))
        lower.append(float(lim.get("lower")))
        upper.append(float(lim.get("upper")))
        names.append(joint.find("child").get("link"))
    if len(origins) != 7:
        raise ValueError(f"{urdf} has {len(origins)} revolute joints, expected the 7 of the "
                         "iiwa; point URDF_PATH at pybullet_data's kuka_iiwa/model.urdf")
    return Chain(np.stack(origins), np.stack(axes), np.array(lower), np.array(upper),
                 tuple(names))


def _axis_angle(axis: torch.Tensor, q: torch.Tensor) -> torch.Tensor:
    """Rodrigues: R = I + sin q [a]x + (1 - cos q) [a]x² for a unit axis a; q (...,) → (...,3,3)."""
    k = torch.zeros(3, 3, dtype=q.dtype, device=q.device)
    k[0, 1], k[0, 2], k[1, 2] = -axis[2], axis[1], -axis[0]
    k = k - k.T
    s, c = torch.sin(q)[..., None, None], torch.cos(q)[..., None, None]
    return torch.eye(3, dtype=q.dtype, device=q.device) + s * k + (1 - c) * (k @ k)


def link_poses(q: torch.Tensor, chain: Chain | None = None) -> torch.Tensor:
    """World poses (..., 8, 4, 4) of the base and the 7 link frames for joints q (..., 7)."""
    chain = chain or load_chain()
    origins = torch.as_tensor(chain.origins, dtype=q.dtype, device=q.device)
    axes = torch.as_tensor(chain.axes, dtype=q.dtype, device=q.device)
    eye = torch.eye(4, dtype=q.dtype, device=q.device).expand(*q.shape[:-1], 4, 4)
    poses = [eye]
    for j in range(q.shape[-1]):
        rot = torch.zeros(*q.shape[:-1], 4, 4, dtype=q.dtype, device=q.device)
        rot[..., :3, :3] = _axis_angle(axes[j], q[..., j])
        rot[..., 3, 3] = 1.0
        poses.append(poses[-1] @ origins[j] @ rot)
    return torch.stack(poses, dim=-3)


def ee_position(q: torch.Tensor, tool_offset: float = TOOL_OFFSET) -> torch.Tensor:
    """Tool point (..., 3): link-7 frame origin + tool_offset · its z axis."""
    pose = link_poses(q)[..., -1, :, :]
    return pose[..., :3, 3] + tool_offset * pose[..., :3, 2]


def ee_position_np(q: np.ndarray, tool_offset: float = TOOL_OFFSET) -> np.ndarray:
    """NumPy convenience wrapper of :func:`ee_position` (float64)."""
    with torch.no_grad():
        return ee_position(torch.as_tensor(np.asarray(q, dtype=np.float64)), tool_offset).numpy()


def link_origins_np(q: np.ndarray) -> np.ndarray:
    """Base, link-frame origins and tool point (..., 9, 3) for drawing the arm."""
    with torch.no_grad():
        qt = torch.as_tensor(np.asarray(q, dtype=np.float64))
        poses = link_poses(qt)
        tool = poses[..., -1, :3, 3] + TOOL_OFFSET * poses[..., -1, :3, 2]
        return torch.cat([poses[..., :3, 3], tool[..., None, :]], dim=-2).numpy()
