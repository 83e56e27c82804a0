from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
import torch

from hdiff.tasks.kuka import KukaTask, score
from hdiff.tasks.kuka.keys import bin_steps
from hdiff.tasks.kuka.kinematics import link_poses


def test_registered_task_attributes(task):
    assert isinstance(task, KukaTask)
    assert task.dof == 7 and task.key_dims == tuple(range(7)) and task.lower_positions_only
    assert task.horizon == 128 and task.dt > 0


def test_dataset_items_and_stats(task, data_dir):
    ds = task.dataset(data_dir, "all")
    assert len(ds) == 8 and len(task.dataset(data_dir, "train")) == 7
    assert len(task.dataset(data_dir, "val")) == 1
    item = ds[3]
    shapes = {k: tuple(v.shape) for k, v in item.items()}
    assert shapes == {"traj": (128, 7), "key_times": (3,), "key_values": (3, 7),
                      "key_var": (3, 7), "upper_target": (128,), "upper_cond": (57,),
                      "inpaint_mask": (128, 7), "inpaint_values": (128, 7)}
    assert item["traj"].dtype == torch.float32 and item["key_times"].dtype == torch.int64
    kt = item["key_times"]
    torch.testing.assert_close(item["key_values"], item["traj"][kt])
    assert kt[0] == 0 and set(kt[1:].tolist()) <= set(bin_steps(128, 10).tolist())
    f = item["upper_target"]
    assert f[kt[1]] == 1 and f[kt[1] - 1] == 0 and f[kt[2]] == 0 and f[kt[2] - 1] == 1
    assert item["inpaint_mask"][0].all() and not item["inpaint_mask"][1:].any()
    torch.testing.assert_close(item["inpaint_values"][0], item["traj"][0])
    cond = item["upper_cond"]
    torch.testing.assert_close(cond[:7], item["traj"][0])
    assert cond[35:39].sum() == 1 and cond[39:43].sum() == 1
    torch.testing.assert_close(cond[43:50], item["traj"][kt[1]])
    assert item["key_var"][0, 0] < item["key_var"][1, 0]
    st = ds.stats
    assert np.all(st["traj_min"] <= st["traj_max"]) and st["roughness"] > 0
    assert st["cond_min"].shape == (57,)
    assert task.dataset_roughness(data_dir) > 0


def test_dataset_errors(task, data_dir, tmp_path):
    with pytest.raises(FileNotFoundError, match="hdiff-datagen task=kuka_stack data_dir="):
        task.dataset(tmp_path)
    bad = tmp_path / "corrupt"
    shutil.copytree(data_dir / "kuka_stack", bad / "kuka_stack")
    with open(bad / "kuka_stack" / "demos.npz", "ab") as f:
        f.write(b"x")
    with pytest.raises(ValueError, match="sha256"):
        task.dataset(bad)
    other = tmp_path / "other"
    shutil.copytree(data_dir / "kuka_stack", other / "kuka_stack")
    meta = json.loads((other / "kuka_stack" / "meta.json").read_text())
    (other / "kuka_stack" / "meta.json").write_text(json.dumps({**meta, "task": "maze2d"}))
    with pytest.raises(ValueError, match="hdiff-datagen task=kuka_stack"):
        task.dataset(other)
    with pytest.raises(ValueError, match="split"):
        task.dataset(data_dir, "test")


def test_perturb_keys_through_task(task, data_dir):
    batch = torch.utils.data.default_collate([task.dataset(data_dir, "all")[i] for i in range(8)])
    a = task.perturb_keys(batch, torch.Generator().manual_seed(1))
    b = task.perturb_keys(batch, torch.Generator().manual_seed(1))
    torch.testing.assert_close(a["key_values"], b["key_values"])
    assert torch.all(a["key_times"][:, 1] < a["key_times"][:, 2])
    torch.testing.assert_close(a["key_values"][:, 0], batch["key_values"][:, 0])
    assert a["traj"] is batch["traj"]


def test_eval_conditions_are_seeded(task, conditions):
    again = task.eval_conditions(4, seed=7)
    for k, v in conditions.items():
        np.testing.assert_array_equal(v, again[k])
    other = task.eval_conditions(2, seed=8)
    assert not np.array_equal(other["q0"], conditions["q0"][:2])
    assert conditions["upper_cond"].shape == (4, 57)
    assert conditions["inpaint_mask"][:, 0].all()
    np.testing.assert_array_equal(conditions["inpaint_values"][:, 0], conditions["q0"])
    assert np.all(conditions["grasp_block"] != conditions["release_block"])


def test_keys_from_upper_snaps_and_falls_back(task, conditions):
    flags = np.zeros((4, 128), np.float32)
    flags[0, 30:60] = 0.9      # -> bins 2, 4
    flags[1, 50:] = 1.0        # never released -> default bins
    flags[2, 40:43] = 1.0      # same bin -> release moves one bin on
    k = task.keys_from_upper(flags, conditions)
    steps = bin_steps(128, 10)
    np.testing.assert_array_equal(k["key_times"][:, 0], 0)
    np.testing.assert_array_equal(k["key_times"][0, 1:], steps[[2, 4]])
    default = list(task.cfg.key_states.default_bins)
    np.testing.assert_array_equal(k["key_times"][1, 1:], steps[default])
    np.testing.assert_array_equal(k["key_times"][2, 1:], steps[[3, 4]])
    # plans take the same path: their flags are 1 exactly between the snapped key times
    plans = task.make_plans(np.zeros((4, 128, 7), np.float32), conditions, {"upper": flags})
    for i in range(4):
        np.testing.assert_array_equal(np.flatnonzero(plans["flags"][i]),
                                      np.arange(k["key_times"][i, 1], k["key_times"][i, 2]))
    np.testing.assert_array_equal(plans["key_fallback"], k["key_fallback"])
    np.testing.assert_array_equal(plans["raw_flags"][0], flags[0] > 0.5)
    np.testing.assert_array_equal(k["key_fallback"], [False, True, False, True])
    np.testing.assert_array_equal(k["key_values"][:, 1], conditions["grasp_q"])
    assert k["key_var"].shape == (4, 3, 7)
    with pytest.raises(ValueError, match="expected flags"):
        task.keys_from_upper(flags[:, :64], conditions)


def test_score_hand_built_plans(task, scene, script, conditions, correct_plans):
    assert correct_plans["success"].all()
    m = score(correct_plans, executed=True)
    assert m["success_rate"] == 1.0 and m["executed_success_rate"] == 1.0
    assert 0 < m["roughness"] < 0.2
    assert m["start_error"] == pytest.approx(0.0, abs=1e-6) and "plan_prior_rms" not in m
    shifted = dict(correct_plans, prior_mean=correct_plans["joints"] + [0.3, 0.4, 0, 0, 0, 0, 0])
    shifted["joints"] = correct_plans["joints"] + [0.03, 0.04, 0, 0, 0, 0, 0]
    m = score(shifted)                        # ‖Δq_0‖ = 0.05 rad, ‖plan − ξ‖ = 0.45 rad
    assert m["start_error"] == pytest.approx(0.05, rel=1e-5)
    assert m["plan_prior_rms"] == pytest.approx(0.45, rel=1e-5)

    # released 5 cm off: the same script aimed at a release block moved 5 cm along x
    moved = conditions["blocks"].copy()
    rows = np.arange(4)
    moved[rows, conditions["release_block"], 0] += 0.05
    joints, flags = script(task, scene, conditions, moved)
    off = task.make_plans(joints, conditions, {"upper": flags})
    assert off["grasp_ok"].all() and not off["place_ok"].any()
    assert score(off)["success_rate"] == 0.0

    # grasps too early: the flag rises 12 steps before the tool reaches the block
    early = correct_plans["flags"].copy()
    for i, t in enumerate(correct_plans["grasp_t"]):
        early[i, t - 12:t] = 1.0
    early_plans = task.make_plans(correct_plans["joints"], conditions, {"upper": early})
    assert not early_plans["grasp_ok"].any() and score(early_plans)["success_rate"] == 0.0


def test_flags_come_from_the_planner(task, conditions, correct_plans):
    with pytest.raises(ValueError, match="contact flags"):
        task.make_plans(correct_plans["joints"], conditions, {})
    from_keys = task.make_plans(correct_plans["joints"], conditions, {
        "key_times": np.stack([np.zeros(4, int), correct_plans["grasp_t"],
                               correct_plans["release_t"]], 1)})
    np.testing.assert_array_equal(from_keys["flags"], correct_plans["flags"])


def test_cost_prefers_correct_plans_and_is_differentiable(task, conditions, correct_plans):
    cond = {k: torch.as_tensor(v) for k, v in conditions.items()}
    good = torch.tensor(correct_plans["joints"], requires_grad=True)
    bad = good.detach() + 0.3
    c_good, c_bad = task.cost(good, cond), task.cost(bad, cond)
    assert c_good.shape == (4,) and torch.all(c_good < c_bad)
    c_good.sum().backward()
    assert torch.isfinite(good.grad).all() and good.grad.abs().sum() > 0
    kt = np.stack([np.zeros(4, int), correct_plans["grasp_t"], correct_plans["release_t"]], 1)
    at_keys = task.cost(good.detach(), {**cond, "key_times": torch.as_tensor(kt)})
    assert torch.all(at_keys < 0.01)


def test_bad_inputs_raise(task, conditions, correct_plans):
    with pytest.raises(ValueError, match=r"\(B, H, 7\)"):
        task.cost(torch.zeros(4, 128, 6), {k: torch.as_tensor(v) for k, v in conditions.items()})
    with pytest.raises(ValueError, match="expected"):
        task.make_plans(np.zeros((4, 64, 7)), conditions, {})
    with pytest.raises(ValueError, match="make_plans"):
        score({"joints": correct_plans["joints"]})
    with pytest.raises(ValueError, match="n_demos"):
        task.generate_dataset("unused", 0, {"n_demos": -1})


def _interpolated(plans):
    """The correct plans with the carry phase replaced by a straight joint-space line
    from the grasp to the release configuration (what a GP mean through the keys does)."""
    joints = plans["joints"].copy()
    for i in range(len(joints)):
        tg, tr = plans["grasp_t"][i], plans["release_t"][i]
        a = np.linspace(0.0, 1.0, tr - tg + 1)[:, None]
        joints[i, tg:tr + 1] = joints[i, tg] * (1 - a) + joints[i, tr] * a
    return joints


def test_replay_fails_drags_and_far_grasps_and_passes_the_oracle(task, conditions,
                                                                correct_plans):
    assert score(dict(correct_plans), executed=True)["executed_success_rate"] == 1.0
    # dragging the held block through the release block: geometric yes, executed no
    drag = task.make_plans(_interpolated(correct_plans), conditions,
                           {"upper": correct_plans["flags"]})
    m = score(drag, executed=True)
    assert m["success_rate"] == 1.0 and m["executed_success_rate"] == 0.0
    assert m["executed_grasp_rate"] == 1.0
    # the flag rises 5 steps before the tool reaches the block: nothing is grasped
    early = np.zeros_like(correct_plans["flags"])
    times = zip(correct_plans["grasp_t"], correct_plans["release_t"], strict=True)
    for i, (tg, tr) in enumerate(times):
        early[i, tg - 5:tr] = 1.0
    plans = {**correct_plans, "flags": early}
    m = score(plans, executed=True)
    assert m["executed_grasp_rate"] == 0.0 and m["executed_success_rate"] == 0.0


def test_carried_block_keeps_its_grasp_offset_in_the_link_frame(scene, conditions,
                                                                correct_plans):
    for i in range(len(correct_plans["joints"])):
        g = int(conditions["grasp_block"][i])
        tg, tr = correct_plans["grasp_t"][i], correct_plans["release_t"][i]
        res = scene.execute(correct_plans["joints"][i].astype(np.float64),
                            correct_plans["flags"][i], g,
                            conditions["blocks"][i].astype(np.float64), 0.025, 0.01)
        link = link_poses(torch.as_tensor(res.joints))[:, -1].numpy()   # (H, 4, 4)
        rel = np.einsum("tji,tj->ti", link[:, :3, :3],
                        res.block_poses[:, g, :3] - link[:, :3, 3])
        drift = np.linalg.norm(rel[tg:tr] - rel[tg], axis=-1)
        # the first step after the grasp lifts the block off the table while the lagging
        # arm still presses down (measured up to 2.04 mm); after that it rides rigidly
        assert res.grasped and drift[1] < 0.003 and drift[2:].max() < 0.002, (i, drift)
