from __future__ import annotations

import numpy as np

from hdiff.tasks.kuka import storage
from hdiff.tasks.kuka.datagen import generate
from hdiff.tasks.kuka.demos import BLOCK_SIZE, DemoConfig, grasp_place_points, min_jerk
from hdiff.tasks.kuka.keys import bin_steps, contact_times
from hdiff.tasks.kuka.kinematics import ee_position_np
from hdiff.tasks.kuka.scene import is_on_top


def _arrays(data_dir):
    return storage.read(data_dir / "kuka_stack", "kuka_stack", "cmd")[0]


def test_flags_binary_one_grasp_then_one_release_on_bins(data_dir):
    a = _arrays(data_dir)
    steps = bin_steps(128, 10)
    for i in range(len(a["joints"])):
        f = a["flags"][i].astype(int)
        g, r = a["grasp_block"][i], a["release_block"][i]
        assert set(np.unique(f)) <= {0, 1}
        assert f[:, [k for k in range(4) if k != g]].sum() == 0
        d = np.diff(f[:, g])
        assert (d == 1).sum() == 1 and (d == -1).sum() == 1
        tg, tr, found = contact_times(f[None, :, g])
        assert found[0] and tg[0] == a["grasp_t"][i] < tr[0] == a["release_t"][i]
        assert tg[0] in steps and tr[0] in steps
        assert g != r


def test_tool_on_block_at_grasp_and_above_target_at_release(data_dir):
    a = _arrays(data_dir)
    for i in range(len(a["joints"])):
        g, r = a["grasp_block"][i], a["release_block"][i]
        tg, tr = a["grasp_t"][i], a["release_t"][i]
        blocks0 = a["block_poses"][i, 0].astype(np.float64)
        ee = ee_position_np(a["joints"][i].astype(np.float64))
        g_pt, p_pt = grasp_place_points(blocks0, g, r, 0.01)
        assert np.linalg.norm(ee[tg] - g_pt) < 5e-3
        assert np.linalg.norm(ee[tr] - p_pt) < 5e-3
        # the held block hangs under the tool during transport, one block above the target
        held = a["block_poses"][i, tr - 1, g]
        assert abs(held[2] - (blocks0[r, 2] + BLOCK_SIZE)) < 0.03
        assert np.linalg.norm(held[:2] - blocks0[r, :2]) < 0.02


def test_demos_stack_and_replay_stacks_again(data_dir, scene):
    a = _arrays(data_dir)
    for i in range(len(a["joints"])):
        g, r = a["grasp_block"][i], a["release_block"][i]
        assert is_on_top(a["final_poses"][i, g], a["final_poses"][i, r])
        res = scene.execute(a["joints"][i].astype(np.float64), a["flags"][i, :, g], g,
                            a["block_poses"][i, 0].astype(np.float64), 0.025, 0.01)
        assert res.grasped
        assert is_on_top(res.final_poses[g], res.final_poses[r])
        # float32 storage perturbs the contact dynamics slightly, never the outcome
        np.testing.assert_allclose(res.final_poses[:, :3], a["final_poses"][i, :, :3], atol=0.01)


def test_generation_is_deterministic_and_worker_independent():
    cfg = DemoConfig()
    one, stats = generate(cfg, 3, seed=5, workers=1, progress=False)
    two, _ = generate(cfg, 3, seed=5, workers=2, progress=False)
    for key in one:
        np.testing.assert_array_equal(one[key], two[key])
    assert stats["n_attempts"] >= 3 and 0 < stats["acceptance"] <= 1


def test_timings_vary_across_demos(data_dir):
    a = _arrays(data_dir)
    assert len(np.unique(a["grasp_t"])) > 1 and len(np.unique(a["release_t"])) > 1


def test_min_jerk_profile():
    q = min_jerk(np.zeros(1), np.ones(1), 10)[:, 0]
    assert q[0] == 0 and q[-1] == 1 and q[5] == 0.5
    assert np.all(np.diff(q) >= 0)
    np.testing.assert_allclose(np.diff(q)[[0, -1]], 10 * 0.1**3 - 15 * 0.1**4 + 6 * 0.1**5)
