"""Scripted pick-and-place demonstrations (one block onto another) with contact flags.

Motion (joint space, minimum-jerk between IK key configurations, zero velocity at each):
``q0 → pre-grasp → grasp (flag 0→1) → lift → pre-place → place (flag 1→0) → retreat``,
then hold.  Segment lengths scale with the largest joint move (peak min-jerk speed
1.875·Δ/T ≤ ``v_max``) plus random slack; the grasp and release steps are then moved up to
the next timing-bin representative step, so every demo's contact events lie exactly on
bin steps (see :mod:`hdiff.tasks.kuka.keys`).  A demo is kept only if its pybullet replay
(position control, flag-driven fixed constraint) leaves the block on its target and the
other blocks where they were.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hdiff.tasks.kuka.keys import bin_steps, select_targets
from hdiff.tasks.kuka.scene import (
    BLOCK_SIZE,
    ReplayResult,
    Scene,
    grasp_point,
    is_on_top,
    rest_pose,
)


@dataclass(frozen=True)
class DemoConfig:
    """Generator settings (``datagen`` node of ``conf/task/kuka_stack.yaml``)."""

    horizon: int = 128
    n_blocks: int = 4
    n_bins: int = 10
    dt: float = 0.05
    substeps: int = 8
    settle_steps: int = 60
    ring_radius: tuple[float, float] = (0.5, 0.7)
    max_azimuth: float = 2.6
    min_block_dist: float = 0.12
    prestack_prob: float = 0.25
    q0_halfwidth: tuple[float, ...] = (2.5, 0.5, 0.8, 0.6, 1.0, 0.6, 1.5)
    q0_min_height: float = 0.25
    grasp_gap: float = 0.01
    attach_tol: float = 0.025
    approach_height: tuple[float, float] = (0.06, 0.12)
    lift_height: tuple[float, float] = (0.12, 0.2)
    short_segment: tuple[int, int] = (6, 10)
    slack: tuple[int, int] = (0, 12)
    v_max: float = 2.5
    ik_tol: float = 5e-3
    grasp_bins: tuple[int, int] = (1, 6)
    moved_tol: float = 0.01
    heuristic_prob: float = 0.5


def min_jerk(q_a: np.ndarray, q_b: np.ndarray, n: int) -> np.ndarray:
    """n+1 samples of q_a + (q_b - q_a)·s(τ), s = 10τ³ - 15τ⁴ + 6τ⁵, τ = k/n (k = 0..n)."""
    tau = np.linspace(0.0, 1.0, n + 1)[:, None]
    s = tau**3 * (10 - 15 * tau + 6 * tau**2)
    return q_a + (q_b - q_a) * s


def piecewise_min_jerk(knots: list[tuple[int, np.ndarray]], horizon: int) -> np.ndarray:
    """Joints (horizon, 7) through ``knots`` [(step, q), ...] (steps increasing from 0),
    holding the last knot to the end."""
    out = np.empty((horizon, len(knots[0][1])))
    for (ta, qa), (tb, qb) in zip(knots[:-1], knots[1:], strict=True):
        out[ta:tb + 1] = min_jerk(qa, qb, tb - ta)
    out[knots[-1][0]:] = knots[-1][1]
    return out


def sample_layout(rng: np.random.Generator, cfg: DemoConfig) -> np.ndarray:
    """Block poses (nb, 7) on a ring around the base, pairwise ≥ ``min_block_dist`` apart;
    with probability ``prestack_prob`` one block starts on top of another."""
    blocks = np.zeros((cfg.n_blocks, 7))
    placed: list[np.ndarray] = []
    while len(placed) < cfg.n_blocks:
        az = rng.uniform(-cfg.max_azimuth, cfg.max_azimuth)
        rad = rng.uniform(*cfg.ring_radius)
        xy = rad * np.array([math.cos(az), math.sin(az)])
        if all(np.linalg.norm(xy - o) >= cfg.min_block_dist for o in placed):
            placed.append(xy)
    for i, xy in enumerate(placed):
        yaw = rng.uniform(-math.pi / 4, math.pi / 4)
        blocks[i, :2], blocks[i, 2] = xy, BLOCK_SIZE / 2
        blocks[i, 3:] = [0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)]
    if rng.random() < cfg.prestack_prob:
        top, bottom = rng.choice(cfg.n_blocks, size=2, replace=False)
        blocks[top, :2] = blocks[bottom, :2]
        blocks[top, 2] = blocks[bottom, 2] + BLOCK_SIZE
    return blocks


def sample_q0(rng: np.random.Generator, scene: Scene, blocks: np.ndarray, cfg: DemoConfig,
              max_tries: int = 50) -> np.ndarray | None:
    """A random collision-free start inside the joint limits with the tool ≥ q0_min_height."""
    half = np.asarray(cfg.q0_halfwidth)
    for _ in range(max_tries):
        q = np.clip(rest_pose(0.0) + rng.uniform(-half, half), scene.lower, scene.upper)
        scene.reset(q, blocks)
        if scene.ee_pose()[0][2] >= cfg.q0_min_height and not scene.in_collision():
            return q
    return None


def free_blocks(blocks: np.ndarray) -> np.ndarray:
    """Mask (nb,) of blocks with nothing on top of them."""
    nb = len(blocks)
    covered = [any(is_on_top(blocks[j], blocks[i]) for j in range(nb) if j != i)
               for i in range(nb)]
    return ~np.array(covered)


def grasp_place_points(blocks: np.ndarray, grasp: int, release: int, gap: float
                       ) -> tuple[np.ndarray, np.ndarray]:
    """Tool targets: ``gap`` above the grasped block's top face, and where the tool is when
    the held block hovers ``gap`` above the release block's top face (one block higher)."""
    return (grasp_point(blocks[grasp], gap),
            grasp_point(blocks[release], gap) + np.array([0.0, 0.0, BLOCK_SIZE]))


def key_configs(scene: Scene, blocks: np.ndarray, grasp: int, release: int, gap: float
                ) -> tuple[np.ndarray, np.ndarray, float]:
    """IK grasp and release configurations (7,), (7,) and the larger IK error (m).

    Each is solved with the rest pose turned to the target's azimuth as null-space pull,
    so it depends only on the block poses (the same at datagen and test time)."""
    g_pt, p_pt = grasp_place_points(blocks, grasp, release, gap)
    az_g, az_p = math.atan2(g_pt[1], g_pt[0]), math.atan2(p_pt[1], p_pt[0])
    q_g, e_g = scene.ik(g_pt, tool_yaw(az_g), rest_pose(az_g))
    q_p, e_p = scene.ik(p_pt, tool_yaw(az_p), rest_pose(az_p))
    return q_g, q_p, max(e_g, e_p)


def tool_yaw(azimuth: float) -> float:
    """Tool yaw for a target at ``azimuth``: the one the rest pose reaches with joint 7 ≈ 0."""
    return azimuth + math.pi


def _segment(dq: np.ndarray, cfg: DemoConfig, rng: np.random.Generator) -> int:
    need = math.ceil(1.875 * float(np.max(np.abs(dq))) / (cfg.v_max * cfg.dt))
    return max(need, cfg.short_segment[1]) + int(rng.integers(cfg.slack[0], cfg.slack[1] + 1))


@dataclass
class Script:
    """A scripted motion: joints (H, 7), grasp-block flags (H,), grasp/release steps."""

    joints: np.ndarray
    flags: np.ndarray
    grasp_t: int
    release_t: int


def script_motion(scene: Scene, rng: np.random.Generator, cfg: DemoConfig, blocks: np.ndarray,
                  q0: np.ndarray, grasp: int, release: int) -> tuple[Script | None, str]:
    """Key configurations by IK, timings (bin steps) and the min-jerk joint path for
    moving block ``grasp`` onto block ``release`` from ``q0``; (None, reason) on failure."""
    q_g, q_p, err = key_configs(scene, blocks, grasp, release, cfg.grasp_gap)
    g_pt, p_pt = grasp_place_points(blocks, grasp, release, cfg.grasp_gap)
    up = np.array([0.0, 0.0, 1.0])
    yaw_g, yaw_p = tool_yaw(math.atan2(g_pt[1], g_pt[0])), tool_yaw(math.atan2(p_pt[1], p_pt[0]))
    q_pre, e1 = scene.ik(g_pt + rng.uniform(*cfg.approach_height) * up, yaw_g, q_g)
    q_lift, e2 = scene.ik(g_pt + rng.uniform(*cfg.lift_height) * up, yaw_g, q_g)
    q_pp, e3 = scene.ik(p_pt + rng.uniform(*cfg.lift_height) * up, yaw_p, q_p)
    q_ret, e4 = scene.ik(p_pt + rng.uniform(*cfg.approach_height) * up, yaw_p, q_p)
    if max(err, e1, e2, e3, e4) > cfg.ik_tol:
        return None, "ik"

    steps = bin_steps(cfg.horizon, cfg.n_bins)
    lo, hi = cfg.short_segment
    d_desc, d_lift, d_place, d_ret = (int(v) for v in rng.integers(lo, hi + 1, size=4))
    t_g_min = _segment(q_pre - q0, cfg, rng) + d_desc
    b_g = max(int(np.searchsorted(steps, t_g_min)), cfg.grasp_bins[0])
    if b_g > cfg.grasp_bins[1]:
        return None, "timing"
    t_g = int(steps[b_g])
    t_r_min = t_g + d_lift + _segment(q_pp - q_lift, cfg, rng) + d_place
    b_r = max(int(np.searchsorted(steps, t_r_min)), b_g + 1)
    if b_r >= cfg.n_bins or steps[b_r] + d_ret > cfg.horizon - 1:
        return None, "timing"
    t_r = int(steps[b_r])
    knots = [(0, q0), (t_g - d_desc, q_pre), (t_g, q_g), (t_g + d_lift, q_lift),
             (t_r - d_place, q_pp), (t_r, q_p), (t_r + d_ret, q_ret)]
    flags = np.zeros(cfg.horizon)
    flags[t_g:t_r] = 1.0
    return Script(piecewise_min_jerk(knots, cfg.horizon), flags, t_g, t_r), "ok"


def make_demo(scene: Scene, rng: np.random.Generator, cfg: DemoConfig) -> tuple[dict | None, str]:
    """One attempt: random layout and start; targets by the test-time rules
    (:func:`keys.select_targets`) with probability ``heuristic_prob``, else a random pair of
    free blocks; script, replay, validate.  Returns (demo dict, "ok") or (None, reason)."""
    blocks = sample_layout(rng, cfg)
    q0 = sample_q0(rng, scene, blocks, cfg)
    if q0 is None:
        return None, "q0"
    if rng.random() < cfg.heuristic_prob:
        scene.set_joints(q0)
        grasp, release = select_targets(blocks, scene.ee_pose()[0])
    else:
        free = np.flatnonzero(free_blocks(blocks))
        grasp = int(rng.choice(free))
        release = int(rng.choice([b for b in free if b != grasp]))
    return demo_from(scene, rng, cfg, blocks, q0, grasp, release)[:2]


def single_demo(scene: Scene, rng: np.random.Generator, cfg: DemoConfig
                ) -> tuple[list[dict] | None, str]:
    """:func:`make_demo` as a datagen attempt (a list of one demo)."""
    demo, reason = make_demo(scene, rng, cfg)
    return (None if demo is None else [demo]), reason


def demo_from(scene: Scene, rng: np.random.Generator, cfg: DemoConfig, blocks: np.ndarray,
              q0: np.ndarray, grasp: int, release: int
              ) -> tuple[dict | None, str, ReplayResult | None]:
    """Script moving ``grasp`` onto ``release`` from (q0, blocks), replay it, validate it:
    the block must end on its target and no other block may move more than
    ``moved_tol``.  Returns (demo dict, "ok", the replay) or (None, reason, replay|None)."""
    script, reason = script_motion(scene, rng, cfg, blocks, q0, grasp, release)
    if script is None:
        return None, reason, None
    res = scene.execute(script.joints, script.flags, grasp, blocks, cfg.attach_tol,
                        cfg.grasp_gap)
    final = res.final_poses
    others = [i for i in range(cfg.n_blocks) if i != grasp]
    moved = np.linalg.norm(final[others, :3] - blocks[others, :3], axis=-1).max()
    if not is_on_top(final[grasp], final[release]):
        return None, "not_stacked", res
    if moved > cfg.moved_tol:
        return None, "knocked", res
    block_flags = np.zeros((cfg.horizon, cfg.n_blocks))
    block_flags[:, grasp] = script.flags
    return {"joints": script.joints, "block_poses": res.block_poses, "flags": block_flags,
            "grasp_block": grasp, "release_block": release, "grasp_t": script.grasp_t,
            "release_t": script.release_t, "final_poses": final}, "ok", res
