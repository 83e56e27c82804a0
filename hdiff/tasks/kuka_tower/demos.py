"""Tower demonstrations: one scripted episode per attempt, one demo window per stage.

An episode draws a tower task (uniformly from ``kinds``), its start layout and goal
(:mod:`goals`) and a start configuration, then scripts and replays its S stages in a row:
stage s is :func:`hdiff.tasks.kuka.demos.demo_from` from the joints and block poses that
stage s − 1's replay left in pybullet (read back after settling), exactly as a planner
meets them at test time.  Every stage is validated like a single-block demo (the block
ends on its target, no other block — the tower included — moves more than
``moved_tol``); an episode is kept only when all its stages are, so the place targets are
1, 2 and 3 blocks high in equal shares (the proportions the tower tasks need).
"""

from __future__ import annotations

import numpy as np

from hdiff.tasks.kuka.demos import DemoConfig, demo_from, sample_q0
from hdiff.tasks.kuka.scene import Scene
from hdiff.tasks.kuka_tower.goals import KINDS, check_kinds, sample_start


def tower_episode(scene: Scene, rng: np.random.Generator, cfg: DemoConfig,
                  kinds: tuple[str, ...] = KINDS) -> tuple[list[dict] | None, str]:
    """One attempt: (the S stage demos, each with ``stage``, ``kind`` and ``episode_pairs``,
    "ok") or (None, "<stage>_<reason>")."""
    kinds = check_kinds(kinds)
    k = int(rng.integers(len(kinds)))
    blocks, pairs = sample_start(rng, cfg, kinds[k])
    q = sample_q0(rng, scene, blocks, cfg)
    if q is None:
        return None, "q0"
    demos = []
    for s, (grasp, release) in enumerate(pairs):
        demo, reason, res = demo_from(scene, rng, cfg, blocks, q, grasp, release)
        if demo is None:
            return None, f"stage{s + 1}_{reason}"
        demo.update(stage=s, kind=KINDS.index(kinds[k]),
                    episode_pairs=np.asarray(pairs, np.int64))
        demos.append(demo)
        blocks, q = res.final_poses, res.final_joints
    return demos, "ok"
