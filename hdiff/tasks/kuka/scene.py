"""The pybullet stacking scene: plane, iiwa, 4 small cubes; IK, collision and replay.

Block poses are 7-vectors ``(x, y, z, qx, qy, qz, qw)`` (pybullet's xyzw quaternion).
A block is *held* while its contact flag is 1, provided the tool was within the grasp
tolerance of the block's grasp point when the flag rose: a fixed constraint then ties it
to the end-effector link with the relative pose it had at that moment.  A flag that rises
away from the block grasps nothing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pybullet as p
import pybullet_data

from hdiff.tasks.kuka.kinematics import EE_LINK, TOOL_OFFSET, URDF_PATH, load_chain

#: edge length of ``cube_small.urdf`` (metres)
BLOCK_SIZE = 0.05
#: joint configuration the IK null space is pulled to, with joint 1 turned to the target
REST_POSE = np.array([0.0, 0.6, 0.0, -1.4, 0.0, 1.1, 0.0])


def rest_pose(azimuth: float) -> np.ndarray:
    """REST_POSE with joint 1 at ``azimuth`` (then the tool points down at that azimuth)."""
    q = REST_POSE.copy()
    q[0] = azimuth
    return q


def is_on_top(a: np.ndarray, b: np.ndarray, xy_tol: float = 0.02, z_tol: float = 0.01,
              size: float = BLOCK_SIZE) -> bool | np.ndarray:
    """Whether block pose ``a`` sits on block pose ``b`` (centres within ``xy_tol``
    horizontally and one block height ± ``z_tol`` apart vertically); broadcasts."""
    a, b = np.asarray(a), np.asarray(b)
    dxy = np.linalg.norm(a[..., :2] - b[..., :2], axis=-1)
    dz = a[..., 2] - b[..., 2] - size
    return (dxy < xy_tol) & (np.abs(dz) < z_tol)


def grasp_point(block: np.ndarray, gap: float, size: float = BLOCK_SIZE) -> np.ndarray:
    """Where the tool grasps a block (pose or position, first 3 entries xyz): ``gap``
    above the centre of its top face (a cube: half an edge above its centre)."""
    return np.asarray(block[:3], float) + np.array([0.0, 0.0, size / 2 + gap])


@dataclass
class ReplayResult:
    """Block poses per step (H, nb, 7), after settling (nb, 7), the executed joints per
    step (H, 7) and after settling (``final_joints``, 7), and whether the block was
    attached when its flag rose (``grasped``).  Everything is read back from pybullet."""

    block_poses: np.ndarray
    final_poses: np.ndarray
    joints: np.ndarray
    grasped: bool
    final_joints: np.ndarray


class Scene:
    """One pybullet DIRECT client holding the stacking scene (reused across demos)."""

    def __init__(self, dt: float = 0.05, substeps: int = 8, settle_steps: int = 60):
        self.dt = dt
        self.substeps, self.settle_steps = substeps, settle_steps
        self.client = p.connect(p.DIRECT)
        cid = self.client
        p.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=cid)
        p.setGravity(0, 0, -9.81, physicsClientId=cid)
        p.setTimeStep(dt / substeps, physicsClientId=cid)
        self.plane = p.loadURDF("plane.urdf", physicsClientId=cid)
        self.robot = p.loadURDF(str(URDF_PATH), useFixedBase=True, physicsClientId=cid)
        self.blocks: list[int] = []
        chain = load_chain()
        self.lower, self.upper = chain.lower, chain.upper
        self._state = p.saveState(physicsClientId=cid)
        self._constraint: int | None = None

    def close(self) -> None:
        if p.isConnected(self.client):
            p.disconnect(self.client)

    # ---- state -----------------------------------------------------------------------
    def reset(self, q: np.ndarray, blocks: np.ndarray) -> None:
        """Restore the saved arm state, set joints, and load fresh blocks at ``blocks``.

        Reloading the blocks drops their contact manifolds and warm-start impulses, so a
        replay depends on nothing but its inputs (not on what the client ran before)."""
        cid = self.client
        self.detach()
        for body in self.blocks:
            p.removeBody(body, physicsClientId=cid)
        p.restoreState(self._state, physicsClientId=cid)
        self.set_joints(q)
        self.blocks = [p.loadURDF("cube_small.urdf", pose[:3].tolist(), pose[3:].tolist(),
                                  physicsClientId=cid) for pose in np.asarray(blocks, float)]

    def set_joints(self, q: np.ndarray) -> None:
        for j in range(7):
            p.resetJointState(self.robot, j, float(q[j]), 0.0, physicsClientId=self.client)

    def joints(self) -> np.ndarray:
        return np.array([s[0] for s in p.getJointStates(self.robot, range(7),
                                                       physicsClientId=self.client)])

    def block_poses(self) -> np.ndarray:
        out = np.empty((len(self.blocks), 7))
        for i, body in enumerate(self.blocks):
            pos, orn = p.getBasePositionAndOrientation(body, physicsClientId=self.client)
            out[i, :3], out[i, 3:] = pos, orn
        return out

    def ee_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """Tool point (3,) and link-7 rotation matrix (3, 3) of the current joints."""
        st = p.getLinkState(self.robot, EE_LINK, computeForwardKinematics=True,
                            physicsClientId=self.client)
        rot = np.array(p.getMatrixFromQuaternion(st[5])).reshape(3, 3)
        return np.array(st[4]) + TOOL_OFFSET * rot[:, 2], rot

    def in_collision(self, margin: float = 0.005) -> bool:
        """Whether the arm (in its current joints) is within ``margin`` of a block, or of the
        plane for links 2-7 (pybullet link indices 1-6; link 1 is mounted on the base)."""
        for other in [self.plane, *self.blocks]:
            for link in range(1, 7) if other == self.plane else range(7):
                if p.getClosestPoints(self.robot, other, margin, linkIndexA=link,
                                      physicsClientId=self.client):
                    return True
        return False

    # ---- grasping --------------------------------------------------------------------
    def attach(self, block: int) -> None:
        """Fix ``block`` to the end-effector link at their current relative pose.

        pybullet places a constraint's parent frame relative to the link's centre-of-mass
        frame (``getLinkState``'s first pose), not its URDF frame; for link 7 these differ
        by 2 cm along z, so the relative pose is taken from the COM frame."""
        self.detach()
        cid = self.client
        st = p.getLinkState(self.robot, EE_LINK, computeForwardKinematics=True,
                            physicsClientId=cid)
        bpos, born = p.getBasePositionAndOrientation(self.blocks[block], physicsClientId=cid)
        inv_pos, inv_orn = p.invertTransform(st[0], st[1])
        rel_pos, rel_orn = p.multiplyTransforms(inv_pos, inv_orn, bpos, born)
        self._constraint = p.createConstraint(
            self.robot, EE_LINK, self.blocks[block], -1, p.JOINT_FIXED, [0, 0, 0],
            parentFramePosition=rel_pos, childFramePosition=[0, 0, 0],
            parentFrameOrientation=rel_orn, physicsClientId=cid)
        p.changeConstraint(self._constraint, maxForce=500, physicsClientId=cid)

    def detach(self) -> None:
        if self._constraint is not None:
            p.removeConstraint(self._constraint, physicsClientId=self.client)
            self._constraint = None

    # ---- inverse kinematics ----------------------------------------------------------
    def ik(self, target: np.ndarray, yaw: float, seed: np.ndarray, refinements: int = 10,
           tol: float = 1e-3) -> tuple[np.ndarray, float]:
        """Joints placing the tool point at ``target`` with the tool pointing down (yaw
        about world z), using null-space IK (limits + rest pose ``seed``) refined by
        re-solving from each solution.  Returns (q within limits, position error in m).
        Leaves the robot at the returned joints."""
        cid = self.client
        orn = p.getQuaternionFromEuler([math.pi, 0.0, yaw])
        link_target = np.asarray(target, float) + np.array([0.0, 0.0, TOOL_OFFSET])
        ranges = (self.upper - self.lower).tolist()
        self.set_joints(seed)
        best_q, best_err = np.asarray(seed, float), np.inf
        for _ in range(refinements):
            sol = p.calculateInverseKinematics(
                self.robot, EE_LINK, link_target.tolist(), orn, lowerLimits=self.lower.tolist(),
                upperLimits=self.upper.tolist(), jointRanges=ranges, restPoses=list(seed),
                maxNumIterations=100, residualThreshold=1e-6, physicsClientId=cid)
            q = np.clip(np.array(sol[:7]), self.lower, self.upper)
            self.set_joints(q)
            err = float(np.linalg.norm(self.ee_pose()[0] - target))
            if err < best_err:
                best_q, best_err = q, err
            if err < tol:
                break
        self.set_joints(best_q)
        return best_q, best_err

    # ---- replay ----------------------------------------------------------------------
    def execute(self, joints: np.ndarray, flags: np.ndarray, grasp_block: int,
                blocks: np.ndarray, grasp_tol: float, grasp_gap: float,
                start: np.ndarray | None = None) -> ReplayResult:
        """Run a plan: joints (H, 7) under position control, ``flags`` (H,) of
        ``grasp_block``.  Step t drives to joints[t] for ``substeps`` physics steps, then
        applies flags[t]: when the flag rises with the tool within ``grasp_tol`` of the
        block's :func:`grasp_point` (``grasp_gap`` above its top face), the block is
        attached until the flag falls; a rise farther away grasps nothing.  After the last
        step the world settles.  The arm starts at ``start`` (the state a previous
        execution left), or at the plan's first joints when None."""
        cid = self.client
        self.reset(joints[0] if start is None else start, blocks)
        horizon = len(joints)
        poses = np.empty((horizon, len(self.blocks), 7))
        executed = np.empty((horizon, 7))
        want_prev = held = grasped = False
        for t in range(horizon):
            p.setJointMotorControlArray(self.robot, range(7), p.POSITION_CONTROL,
                                        targetPositions=joints[t].tolist(),
                                        forces=[300.0] * 7, physicsClientId=cid)
            for _ in range(self.substeps if t > 0 else 1):
                p.stepSimulation(physicsClientId=cid)
            want = bool(flags[t] > 0.5)
            if want and not want_prev:
                block = self.block_poses()[grasp_block]
                dist = np.linalg.norm(self.ee_pose()[0] - grasp_point(block, grasp_gap))
                if dist < grasp_tol:
                    self.attach(grasp_block)
                    held = grasped = True
            elif held and not want:
                self.detach()
                held = False
            want_prev = want
            poses[t] = self.block_poses()
            executed[t] = self.joints()
        self.detach()
        for _ in range(self.settle_steps):
            p.stepSimulation(physicsClientId=cid)
        return ReplayResult(poses, self.block_poses(), executed, grasped, self.joints())
