"""KUKA towers: goals, the scorer on hand-built block poses, and staged execution in
pybullet (the oracle builds every tower, a block dropped mid-carry loses exactly its
pair, the next stage starts from the state pybullet reports)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from omegaconf import OmegaConf

from hdiff.tasks import get_task
from hdiff.tasks.kuka.demos import DemoConfig
from hdiff.tasks.kuka.scene import BLOCK_SIZE, Scene, is_on_top
from hdiff.tasks.kuka_tower import KukaTowerTask
from hdiff.tasks.kuka_tower.demos import tower_episode
from hdiff.tasks.kuka_tower.goals import KINDS, sample_start, unconditional_order
from hdiff.tasks.kuka_tower.scoring import score_episodes

CONF = Path(__file__).resolve().parents[3] / "conf" / "task" / "kuka_tower.yaml"
Z0 = BLOCK_SIZE / 2


@pytest.fixture(scope="module")
def task() -> KukaTowerTask:
    return get_task(OmegaConf.load(CONF))


@pytest.fixture(scope="module")
def scene():
    s = Scene()
    yield s
    s.close()


@pytest.fixture(scope="module")
def episodes(task):
    return task.eval_conditions(2, seed=3)


def oracle_run(task, episodes, scene, edit=None):
    """Stage by stage: the oracle's reference plan (``edit(stage, plans)`` may change it),
    executed from the state pybullet left; the merged plans."""
    state, stages = task.start_state(episodes), []
    for s in range(task.n_stages):
        cond = task.stage_conditions(episodes, state, s, scene)
        ref = cond["reference"]
        plans = task.make_plans(ref[..., :7], cond, {"upper": ref[..., 7]})
        if edit is not None:
            edit(s, plans)
        state = task.execute_stage(plans, state, scene)
        stages.append(plans)
    return task.merge_stages(episodes, stages)


def table_pose(x, y, z=Z0):
    return np.array([x, y, z, 0, 0, 0, 1.0])


# ---- goals -------------------------------------------------------------------------------
@pytest.mark.parametrize("kind", KINDS)
def test_every_goal_builds_one_tower_bottom_up(kind):
    cfg = DemoConfig()
    for k in range(20):
        blocks, pairs = sample_start(np.random.default_rng([k]), cfg, kind)
        assert len(pairs) == 3
        for (top, _), (_, bottom) in zip(pairs[:-1], pairs[1:], strict=True):
            assert bottom == top                    # each stage builds on the last block
        assert len({p[0] for p in pairs} | {pairs[0][1]}) == 4
        stacked = [(a, b) for a in range(4) for b in range(4)
                   if a != b and is_on_top(blocks[a], blocks[b])]
        if kind == "rearrangement":
            (a, b), = stacked
            assert pairs[0][0] == a and pairs[0][1] != b     # first move takes a off b
            assert b in [p[0] for p in pairs[1:]]
        else:
            assert stacked == []


def test_unconditional_rule_on_a_hand_built_layout():
    blocks = np.stack([table_pose(0.7, 0.0), table_pose(0.5, 0.0),
                       table_pose(0.0, 0.6), table_pose(0.5, 0.25)])
    # bottom: nearest the base (block 1 at 0.5 m; 3 at 0.56, 2 at 0.6, 0 at 0.7); then
    # by distance to block 1: 0 (0.2), 3 (0.25), 2 (0.78)
    assert unconditional_order(blocks) == [1, 0, 3, 2]


# ---- scoring on hand-built poses ---------------------------------------------------------
def tower(order, x=0.6, y=0.0):
    """Block poses with ``order`` stacked bottom to top at (x, y); others on the table."""
    poses = np.stack([table_pose(0.0, 0.5 + 0.1 * i) for i in range(4)])
    for level, b in enumerate(order):
        poses[b] = table_pose(x, y, Z0 + level * BLOCK_SIZE)
    return poses


PAIRS = np.array([[[1, 0], [2, 1], [3, 2]]])


def test_full_tower_scores_three_of_three():
    stages = np.stack([tower([0, 1]), tower([0, 1, 2]), tower([0, 1, 2, 3])])[None]
    out = score_episodes(PAIRS, stages, np.ones((1, 3), bool))
    assert out["credit"][0] == 1 and out["full_tower"][0]
    assert out["failure_stage"][0] == 3 and out["failure_cause"][0] == "none"


def test_missed_grasp_loses_only_its_stage_and_is_named():
    # stage 2 grasps nothing (block 2 stays on the table); stage 3 puts 3 on block 2 there
    s2 = tower([0, 1])
    s3 = s2.copy()
    s3[3] = s3[2] + np.array([0, 0, BLOCK_SIZE, 0, 0, 0, 0])
    stages = np.stack([tower([0, 1]), s2, s3])[None]
    out = score_episodes(PAIRS, stages, np.array([[True, False, True]]))
    np.testing.assert_array_equal(out["made"][0], [True, False, True])
    assert out["credit"][0] == pytest.approx(2 / 3) and not out["full_tower"][0]
    assert out["failure_stage"][0] == 1 and out["failure_cause"][0] == "grasp"


def test_a_knocked_tower_keeps_the_credit_of_pairs_made_before():
    # stage 2 knocks the tower over: block 1 lies on the table, block 2 was not placed
    knocked = tower([0])
    knocked[1], knocked[2] = table_pose(0.8, 0.3), table_pose(0.8, -0.3)
    stages = np.stack([tower([0, 1]), knocked, knocked])[None]
    out = score_episodes(PAIRS, stages, np.ones((1, 3), bool))
    np.testing.assert_array_equal(out["made"][0], [True, False, False])
    assert out["credit"][0] == pytest.approx(1 / 3)
    assert out["failure_stage"][0] == 1 and out["failure_cause"][0] == "knocked"
    np.testing.assert_array_equal(out["final_hold"][0], [False, False, False])


def test_a_stage_that_places_but_topples_the_lower_pair_fails_there():
    toppled = tower([0])
    toppled[1] = table_pose(0.8, 0.3)
    toppled[2] = table_pose(0.8, 0.3, Z0 + BLOCK_SIZE)      # 2 sits on 1, but 1 fell off 0
    stages = np.stack([tower([0, 1]), toppled, toppled])[None]
    out = score_episodes(PAIRS, stages, np.ones((1, 3), bool))
    np.testing.assert_array_equal(out["made"][0], [True, True, False])
    assert out["failure_stage"][0] == 1 and out["failure_cause"][0] == "knocked"
    assert not out["full_tower"][0]


# ---- staged execution in pybullet --------------------------------------------------------
def test_the_oracle_builds_every_tower(task, episodes, scene):
    plans = oracle_run(task, episodes, scene)
    assert set(np.asarray(plans["kind"]).tolist()) == {0, 1, 2}
    metrics = task.score(plans)
    for kind in KINDS:
        assert metrics[f"{kind}_partial_credit"] == 1.0
        assert metrics[f"{kind}_full_tower_rate"] == 1.0
    # the tower really stands in pybullet: 4 blocks, each one block above the next
    final = plans["final_poses"][:, -1]
    for e, pairs in enumerate(plans["pairs"]):
        bottom = pairs[0, 1]
        assert final[e, bottom, 2] == pytest.approx(Z0, abs=0.005)
        assert final[e, pairs[-1, 0], 2] == pytest.approx(Z0 + 3 * BLOCK_SIZE, abs=0.01)


def test_a_block_dropped_mid_carry_loses_exactly_its_pair(task, episodes, scene):
    def drop_at_stage_2(stage, plans):
        if stage == 1:       # release halfway between grasp and place, high in the air
            for e in range(len(plans["flags"])):
                tg, tr = int(plans["grasp_t"][e]), int(plans["release_t"][e])
                plans["flags"][e, (tg + tr) // 2:] = 0.0

    plans = oracle_run(task, episodes, scene, drop_at_stage_2)
    assert plans["executed_grasped"].all()
    # stage 3 builds on the dropped block where it landed: only pair 2 is lost
    np.testing.assert_array_equal(plans["made"], np.tile([True, False, True], (6, 1)))
    np.testing.assert_array_equal(plans["final_hold"], plans["made"])
    np.testing.assert_allclose(plans["credit"], 2 / 3)
    assert (plans["failure_stage"] == 1).all() and (plans["failure_cause"] == "place").all()


def test_each_stage_starts_from_the_state_pybullet_reports(task, episodes, scene):
    one = {k: v[:1] for k, v in episodes.items()}
    state = task.start_state(one)
    cond = task.stage_conditions(one, state, 0, scene)
    ref = cond["reference"]
    plans = task.make_plans(ref[..., :7], cond, {"upper": ref[..., 7]})
    new = task.execute_stage(plans, state, scene)
    np.testing.assert_array_equal(new["blocks"][0], scene.block_poses())
    np.testing.assert_array_equal(new["q"][0], scene.joints())
    # the simulator's state is not the plan's: the arm lags, the block settles
    assert not np.array_equal(new["q"][0], ref[0, -1, :7].astype(np.float64))
    nxt = task.stage_conditions(one, new, 1, scene)
    np.testing.assert_array_equal(nxt["blocks"][0], new["blocks"][0].astype(np.float32))
    np.testing.assert_array_equal(nxt["q0"][0], new["q"][0].astype(np.float32))
    np.testing.assert_array_equal(nxt["inpaint_values"][0, 0], nxt["q0"][0])


def test_tower_demos_chain_the_replayed_state_and_rise_one_block_per_stage(scene):
    cfg = DemoConfig()
    for k in range(10):
        demos, reason = tower_episode(scene, np.random.default_rng([5, k]), cfg)
        if demos is not None:
            break
    else:
        pytest.fail(f"no valid tower episode in 10 attempts (last: {reason})")
    assert [d["stage"] for d in demos] == [0, 1, 2]
    for prev, nxt in zip(demos[:-1], demos[1:], strict=True):
        np.testing.assert_allclose(nxt["block_poses"][0], prev["final_poses"], atol=2e-3)
    for s, d in enumerate(demos):
        target = d["final_poses"][d["release_block"]]
        assert target[2] == pytest.approx(Z0 + s * BLOCK_SIZE, abs=0.01)
