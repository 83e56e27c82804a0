"""Scoring staged tower executions the way Diffuser scores its KUKA tasks.

Inputs per episode: the goal ``pairs`` (S, 2) of (top, bottom), the block poses read back
from pybullet after each stage's execution ``stage_poses`` (S, nb, 7), and whether each
stage's grasp attached its block ``grasped`` (S,).

* **made** (S,): stage s's pair holds right after stage s (``scene.is_on_top``).  Diffuser
  counts each correct new pair once, when it is made: **partial credit** = Σ_s made_s / S.
  A stage that knocks the tower over loses its own pair (it does not hold) and every later
  stage whose pair does not hold; pairs made before keep their credit.
* **standing** (S,): pairs 0..s all hold after stage s; ``full_tower`` = standing at the
  last stage (every pair stands at the end).
* **first failure**: the first stage s where the stage's pair is not made or a pair that
  stood before stage s no longer does, with its cause:
  ``grasp`` (the grasp attached nothing), ``knocked`` (an earlier pair fell),
  ``place`` (the block was carried but does not sit on its target).  ``none`` and stage S
  when every stage succeeded.
"""

from __future__ import annotations

import numpy as np

from hdiff.tasks.kuka.scene import is_on_top

#: failure causes, in the order they are checked
CAUSES = ("grasp", "knocked", "place")


def pairs_hold(poses: np.ndarray, pairs: np.ndarray) -> np.ndarray:
    """(E, P) whether block ``top`` sits on block ``bottom`` for each pair, in block poses
    (E, nb, 7) and pairs (E, P, 2) of (top, bottom)."""
    poses, pairs = np.asarray(poses), np.asarray(pairs, dtype=np.int64)
    rows = np.arange(len(poses))[:, None]
    return is_on_top(poses[rows, pairs[..., 0]], poses[rows, pairs[..., 1]])


def score_episodes(pairs: np.ndarray, stage_poses: np.ndarray, grasped: np.ndarray
                   ) -> dict[str, np.ndarray]:
    """Per-episode arrays for pairs (E, S, 2), stage_poses (E, S, nb, 7), grasped (E, S):
    ``made`` / ``standing`` (E, S) bool, ``final_hold`` (E, S) (each pair after the last
    stage), ``credit`` (E,) in [0, 1], ``full_tower`` (E,) bool, ``failure_stage`` (E,)
    int (0-based; S when none) and ``failure_cause`` (E,) str."""
    pairs = np.asarray(pairs, dtype=np.int64)
    stage_poses, grasped = np.asarray(stage_poses), np.asarray(grasped, dtype=bool)
    e, s = pairs.shape[:2]
    # hold[i, k, j]: after stage k, does pair j hold?
    hold = np.stack([pairs_hold(stage_poses[:, k], pairs) for k in range(s)], 1)
    made = hold[:, np.arange(s), np.arange(s)]
    upto = np.tril(np.ones((s, s), dtype=bool))            # pairs 0..k after stage k
    standing = np.all(hold | ~upto[None], axis=-1)
    before = np.tril(np.ones((s, s), dtype=bool), -1)      # pairs 0..k-1
    stood = np.concatenate([np.ones((e, 1), bool), standing[:, :-1]], 1)
    fell = stood & np.any(before[None] & ~hold, axis=-1)
    failed = ~made | fell
    stage = np.where(failed.any(1), failed.argmax(1), s)
    rows, at = np.arange(e), np.minimum(stage, s - 1)
    cause = np.where(stage == s, "none",
                     np.where(~grasped[rows, at], "grasp",
                              np.where(fell[rows, at], "knocked", "place")))
    return {"made": made, "standing": standing, "final_hold": hold[:, -1],
            "credit": made.mean(1), "full_tower": standing[:, -1],
            "failure_stage": stage.astype(np.int64), "failure_cause": cause.astype(str)}


def summarise(scores: dict[str, np.ndarray]) -> dict[str, float]:
    """Metrics of one task's episodes: ``partial_credit`` and ``full_tower_rate`` (0..1),
    ``pairs_standing`` (share of goal pairs standing at the end), and the share of
    episodes whose first failure is at each stage (``first_failure_stage<k>``, k = 1..S)
    and of each cause (``first_failure_<cause>``)."""
    n_stages = scores["made"].shape[1]
    out = {"partial_credit": float(np.mean(scores["credit"])),
           "full_tower_rate": float(np.mean(scores["full_tower"])),
           "pairs_standing": float(np.mean(scores["final_hold"]))}
    for k in range(n_stages):
        out[f"first_failure_stage{k + 1}"] = float(np.mean(scores["failure_stage"] == k))
    for cause in CAUSES:
        out[f"first_failure_{cause}"] = float(np.mean(scores["failure_cause"] == cause))
    return out
