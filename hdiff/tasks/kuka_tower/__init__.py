"""KUKA towers (``task=kuka_tower``): Diffuser's three 4-block tasks, planned and executed
stage by stage in pybullet (docs/kuka_tower.md).

The planning problem of one stage is ``kuka_stack``'s — move the grasp block onto the
release block from a start configuration, with the same key states, flags, task vector
and metrics — so every method plans a stage exactly as it plans a single move.  What this
task adds is the loop around it (:func:`hdiff.pipeline.evaluate.plan_tasks` runs it for
tasks with ``n_stages > 1``):

1. :meth:`KukaTowerTask.eval_conditions` gives the fixed episodes: for each tower task in
   ``towers.kinds``, ``eval.n_tasks`` seeded start layouts, start configurations and goals
   (:mod:`goals`).  An episode is kept only when the scripted oracle (the demo script at
   its fastest, replanned from the simulator's state at every stage) builds its whole tower
   in pybullet, as single-block evaluation scenes are redrawn when the demo script cannot
   do them; ``oracle_redraws`` counts the episodes drawn again.
2. :meth:`stage_conditions` turns the current state — joints and block poses read back
   from pybullet — and stage s's pair into a stage's conditions (``kuka_stack``'s, plus
   ``reference``, the oracle's plan from that state, which ``method=data`` plans).
3. :meth:`execute_stage` runs every stage plan from that state (a block attaches only
   within ``eval.grasp_tol`` of its grasp point) and reads the new state back.
4. :meth:`merge_stages` stacks the stages into one ``plans.npz`` (arrays (E, S, ...)) and
   :func:`scoring.score_episodes` scores it: partial credit, full towers, first failure.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from omegaconf import DictConfig

from hdiff.tasks import register_task
from hdiff.tasks.kuka import KukaTask
from hdiff.tasks.kuka import score as stage_score
from hdiff.tasks.kuka.demos import sample_q0
from hdiff.tasks.kuka.scene import Scene
from hdiff.tasks.kuka_tower import viz
from hdiff.tasks.kuka_tower.demos import tower_episode
from hdiff.tasks.kuka_tower.goals import KINDS, check_kinds, sample_start
from hdiff.tasks.kuka_tower.scoring import pairs_hold, score_episodes, summarise

#: per-stage arrays of an episode's plans that :meth:`KukaTowerTask.merge_stages` keeps
STAGE_KEYS = ("joints", "flags", "raw_flags", "key_fallback", "grasp_block", "release_block",
              "blocks", "grasp_point", "place_point", "q0", "grasp_t", "release_t",
              "grasp_ok", "place_ok", "success", "grasp_dist", "place_dist", "key_times",
              "upper", "prior_mean", "grasp_delay", "release_delay", "executed_grasped",
              "final_poses", "final_joints")
#: per-step executed arrays, kept for the first :data:`RECORDED` episodes only (the
#: pictures); the scores need only the settled state after each stage
STEP_KEYS = {"executed_joints": "recorded_joints",
             "executed_block_poses": "recorded_block_poses"}
RECORDED = 6


@register_task("kuka_tower")
class KukaTowerTask(KukaTask):
    """Staged tower building; configured by ``conf/task/kuka_tower.yaml``."""

    demo_attempt = staticmethod(tower_episode)
    demos_per_attempt = 3       # one per stage (n_blocks - 1 for the 4 blocks)

    def __init__(self, cfg: DictConfig):
        super().__init__(cfg)
        self.kinds = check_kinds(cfg.towers.kinds)
        self.n_stages = self.n_blocks - 1
        if self.n_stages != self.demos_per_attempt:
            raise ValueError(f"task.n_blocks={self.n_blocks}: the tower tasks build 4 blocks "
                             "in 3 stages (hdiff/tasks/kuka_tower/goals.py); use n_blocks=4")

    # ---- episodes --------------------------------------------------------------------
    def eval_conditions(self, n: int | None = None, seed: int | None = None
                        ) -> dict[str, np.ndarray]:
        """``n`` (default ``eval.n_tasks``) episodes per tower task in ``towers.kinds``,
        E = n·K in all: ``kind`` (E,) index into :data:`goals.KINDS`, ``pairs`` (E, S, 2),
        start ``blocks`` (E, nb, 7) and ``q0`` (E, 7), ``rng_key`` (E, 4) (the seed of each
        stage's oracle script) and ``oracle_redraws`` (E,)."""
        n = int(self.cfg.eval.n_tasks if n is None else n)
        seed = int(self.cfg.eval.seed if seed is None else seed)
        return dict(_episodes(self, n, seed))

    def _draw_episode(self, scene: Scene, key: list[int]) -> dict | None:
        rng = np.random.default_rng(key)
        kind = KINDS[key[1]]
        blocks, pairs = sample_start(rng, self.demo_cfg, kind)
        q0 = sample_q0(rng, scene, blocks, self.demo_cfg)
        if q0 is None:
            return None
        ep = {"kind": np.int64(key[1]), "pairs": np.asarray(pairs, np.int64),
              "blocks": blocks.astype(np.float32), "q0": q0.astype(np.float32),
              "rng_key": np.asarray(key, np.int64)}
        state = {"q": q0[None], "blocks": blocks[None]}
        batch = {k: v[None] for k, v in ep.items()}
        for s in range(self.n_stages):
            cond = self.stage_conditions(batch, state, s, scene)
            if not cond["reference_ok"][0]:
                return None
            ref = cond["reference"]
            plans = {"joints": ref[..., :7], "flags": ref[..., 7],
                     "grasp_block": cond["grasp_block"], "release_block": cond["release_block"]}
            state = self.execute_stage(plans, state, scene)
            if not plans["executed_success"][0]:
                return None
        return ep

    def start_state(self, episodes: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        return {"q": np.asarray(episodes["q0"], np.float64),
                "blocks": np.asarray(episodes["blocks"], np.float64)}

    def stage_conditions(self, episodes: dict[str, np.ndarray], state: dict[str, np.ndarray],
                         stage: int, scene: Scene | None = None) -> dict[str, np.ndarray]:
        """Stage ``stage``'s conditions for every episode from ``state`` (joints ``q`` and
        block poses ``blocks`` read back from pybullet): ``kuka_stack``'s condition rows
        (:meth:`task_row`) for the stage's pair, plus ``reference`` (E, H, 8), the oracle's
        joints and flags (the fastest demo script from this state; holding still with no
        flag where IK or timing rule it out, ``reference_ok`` False)."""
        rows = []
        with self.scene(scene) as scene:
            for e in range(len(state["q"])):
                rng = np.random.default_rng([*episodes["rng_key"][e].tolist(), stage])
                g, r = (int(v) for v in episodes["pairs"][e, stage])
                row, script = self.task_row(scene, rng, state["blocks"][e], state["q"][e], g, r)
                if script is None:
                    ref = np.concatenate([np.repeat(state["q"][e][None], self.horizon, 0),
                                          np.zeros((self.horizon, 1))], 1)
                else:
                    ref = np.concatenate([script.joints, script.flags[:, None]], 1)
                rows.append({**row, "reference": ref.astype(np.float32),
                             "reference_ok": np.bool_(script is not None),
                             "stage": np.int64(stage)})
        return self.stack_rows(rows)

    def execute_stage(self, plans: dict[str, np.ndarray], state: dict[str, np.ndarray],
                      scene: Scene | None = None) -> dict[str, np.ndarray]:
        """Run each stage plan in pybullet from ``state`` (:meth:`Scene.execute` with the
        arm at the state's joints and the blocks at their poses, both as read back).
        Adds the executed ``executed_joints`` (E, H, 7), ``executed_block_poses``
        (E, H, nb, 7), ``executed_grasped`` (E,),
        ``executed_success`` (E,) and the settled ``final_poses`` / ``final_joints`` to
        ``plans``; returns the new state (those last two, read back)."""
        cfg = self.demo_cfg
        tol = float(self.cfg.eval.grasp_tol)
        out: dict[str, list] = {k: [] for k in ("executed_joints", "executed_block_poses",
                                                "executed_grasped", "final_poses",
                                                "final_joints")}
        with self.scene(scene) as scene:
            for e in range(len(state["q"])):
                res = scene.execute(np.asarray(plans["joints"][e], np.float64),
                                    np.asarray(plans["flags"][e]), int(plans["grasp_block"][e]),
                                    state["blocks"][e], tol, cfg.grasp_gap,
                                    start=state["q"][e])
                for key, value in zip(out, (res.joints, res.block_poses, res.grasped,
                                            res.final_poses, res.final_joints), strict=True):
                    out[key].append(value)
        stacked = {k: np.asarray(v) for k, v in out.items()}
        plans.update(stacked)
        pair = np.stack([plans["grasp_block"], plans["release_block"]], -1)[:, None]
        plans["executed_success"] = pairs_hold(stacked["final_poses"], pair)[:, 0]
        return {"q": stacked["final_joints"], "blocks": stacked["final_poses"]}

    def merge_stages(self, episodes: dict[str, np.ndarray], stages: list[dict[str, np.ndarray]]
                     ) -> dict[str, np.ndarray]:
        """One ``plans`` dict: each of :data:`STAGE_KEYS` stacked to (E, S, ...), the
        per-step executions of the first :data:`RECORDED` episodes (``recorded_joints``
        (R, S, H, 7), ``recorded_block_poses`` (R, S, H, nb, 7)), the episodes' ``kind``,
        ``pairs``, start ``blocks`` / ``q0`` (``start_blocks`` / ``start_q``), the
        scorer's per-episode arrays, and the scalars of stage 1."""
        plans: dict[str, np.ndarray] = {}
        for key in STAGE_KEYS:
            if all(key in st for st in stages):
                plans[key] = np.stack([np.asarray(st[key]) for st in stages], 1)
        for key, name in STEP_KEYS.items():
            plans[name] = np.stack([np.asarray(st[key][:RECORDED], np.float32)
                                    for st in stages], 1)
        for key, value in stages[0].items():
            if np.ndim(value) == 0:
                plans[key] = np.asarray(value)
        plans.update(kind=np.asarray(episodes["kind"]), pairs=np.asarray(episodes["pairs"]),
                     start_blocks=np.asarray(episodes["blocks"]),
                     start_q=np.asarray(episodes["q0"]),
                     kind_names=np.asarray(KINDS), n_stages=np.int64(self.n_stages))
        plans.update(score_episodes(plans["pairs"], plans["final_poses"],
                                    plans["executed_grasped"]))
        return plans

    # ---- scoring ---------------------------------------------------------------------
    def score(self, plans: dict[str, np.ndarray], closed_loop: bool = False
              ) -> dict[str, float]:
        """Per tower task ``<kind>_<metric>`` (:func:`scoring.summarise`: partial credit,
        full-tower rate, pairs standing, first failure by stage and cause), the same over
        all episodes without a prefix, and the stage plans' own ``kuka_stack`` metrics
        (geometric ``success_rate``, ``roughness``, ...; ``stage_executed_success_rate``:
        the stage's block on its target after its execution).  Every evaluation executes
        (the next stage starts from the executed state), so ``closed_loop`` changes
        nothing."""
        scores = score_episodes(plans["pairs"], plans["final_poses"], plans["executed_grasped"])
        out = summarise(scores)
        kinds = np.asarray(plans["kind"])
        for k in np.unique(kinds):
            rows = kinds == k
            part = {key: v[rows] for key, v in scores.items()}
            out.update({f"{KINDS[int(k)]}_{m}": v for m, v in summarise(part).items()})
        flat = _flat_stages(plans)
        out.update(stage_score(flat))
        out["stage_executed_success_rate"] = float(np.mean(plans["executed_grasped"]
                                                           & scores["made"]))
        return out

    # ---- pictures --------------------------------------------------------------------
    def plot_plans(self, plans: dict[str, np.ndarray], path: Path, max_plans: int = 8) -> Path:
        return viz.plot_episodes(plans, path, max_episodes=max(1, max_plans // self.n_stages))

    def log_rerun(self, plans: dict[str, np.ndarray], recording: Any) -> None:
        viz.log_episodes(plans, recording)


def _flat_stages(plans: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The stage plans as E·S single-move plans (``kuka_stack``'s layout)."""
    e, s = np.asarray(plans["joints"]).shape[:2]
    flat = {}
    for key in ("joints", "flags", "grasp_point", "place_point", "raw_flags", "key_fallback",
                "grasp_delay", "release_delay", "q0", "prior_mean"):
        if key in plans:
            v = np.asarray(plans[key])
            flat[key] = v.reshape(e * s, *v.shape[2:])
    for key in ("grasp_tol", "place_tol"):
        if key in plans:
            flat[key] = plans[key]
    return flat


def _episodes(task: KukaTowerTask, n: int, seed: int) -> dict[str, np.ndarray]:
    """The fixed episodes (see :meth:`KukaTowerTask.eval_conditions`), computed once per
    process for each (config, n, seed): drawing them replays the oracle in pybullet."""
    key = (repr(task.cfg), n, seed)
    if key not in _EPISODE_CACHE:
        rows = []
        with task.scene() as scene:
            for kind in task.kinds:
                k_index = KINDS.index(kind)
                for i in range(n):
                    for redraw in range(1000):
                        ep = task._draw_episode(scene, [seed, k_index, i, redraw])
                        if ep is not None:
                            rows.append({**ep, "oracle_redraws": np.int64(redraw)})
                            break
                    else:
                        raise ValueError(f"no {kind} episode the oracle can build for task {i} "
                                         "in 1000 draws; loosen the datagen settings in "
                                         "conf/task/kuka_tower.yaml")
        _EPISODE_CACHE[key] = {k: np.stack([r[k] for r in rows]) for k in rows[0]}
    return {k: v.copy() for k, v in _EPISODE_CACHE[key].items()}


_EPISODE_CACHE: dict[tuple, dict[str, np.ndarray]] = {}

__all__ = ["KukaTowerTask"]
