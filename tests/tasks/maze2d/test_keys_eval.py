from __future__ import annotations

import numpy as np
import pytest
import torch

from hdiff.tasks.maze2d.windows import KeySpec, key_times

from .conftest import make_task


def hand_window(h: int = 128) -> np.ndarray:
    t = np.arange(h, dtype=np.float64)
    return np.stack([t, 10 + t, 100 + t, 1000 + t], axis=-1)   # dim d at step t is d-offset + t


def test_key_state_extraction_on_hand_built_window():
    spec = KeySpec(128, 8, 1e-4, 1e-2, 0.25, 2e-4)
    times = key_times(128, 8)
    np.testing.assert_array_equal(times, [0, 14, 28, 42, 56, 71, 85, 99, 113, 127])
    item = spec.window_item(hand_window())
    np.testing.assert_array_equal(item["key_values"][:, 0], times)
    np.testing.assert_array_equal(item["upper_target"][:, 3], 1000 + times[1:-1])
    np.testing.assert_array_equal(item["upper_cond"], [0, 10, 100, 1000, 127, 137])
    var = item["key_var"]
    np.testing.assert_allclose(var[0], [1e-4] * 4, rtol=1e-6)
    np.testing.assert_allclose(var[1:-1], np.tile([1e-2, 1e-2, 0.25, 0.25], (8, 1)))
    assert var[-1, 0] == np.float32(2e-4) and np.isinf(var[-1, 2:]).all()
    mask = item["inpaint_mask"]
    assert mask[0].all() and mask[-1, :2].all() and not mask[-1, 2:].any() and mask.sum() == 6


def test_perturbation_is_deterministic_bounded_and_ordered():
    task = make_task(**{"perturb.time_jitter": 20})
    spec = task.spec
    items = [spec.window_item(hand_window() + i) for i in range(64)]
    batch = {k: torch.from_numpy(np.stack([it[k] for it in items])) for k in items[0]}
    out1 = task.perturb_keys(batch, torch.Generator().manual_seed(5))
    out2 = task.perturb_keys(batch, torch.Generator().manual_seed(5))
    out3 = task.perturb_keys(batch, torch.Generator().manual_seed(6))
    for k in batch:
        assert out1[k].dtype == batch[k].dtype and out1[k].shape == batch[k].shape
        torch.testing.assert_close(out1[k], out2[k])
    assert not torch.equal(out1["key_times"], out3["key_times"])
    t = out1["key_times"]
    assert (t[:, 0] == 0).all() and (t[:, -1] == 127).all() and (t.diff(dim=1) > 0).all()
    assert (t - batch["key_times"]).abs().max() <= 20
    torch.testing.assert_close(out1["key_values"][:, [0, -1]], batch["key_values"][:, [0, -1]])
    dy = out1["key_values"][:, 1:-1] - batch["key_values"][:, 1:-1]
    assert abs(dy[..., :2].std().item() - 0.05) < 0.01
    assert abs(dy[..., 2:].std().item() - 0.2) < 0.04
    torch.testing.assert_close(out1["traj"], batch["traj"])


def test_error_keys_add_one_whole_measured_error_set_per_window():
    """``method.perturb = errors``: every window's waypoints move by one of the given
    error sets exactly (all of its waypoints together), each set about equally often;
    start, goal and the trajectory stay; the times get Alg. 2's dC."""
    task = make_task(**{"perturb.time_jitter": 3})
    items = [task.spec.window_item(hand_window() + i) for i in range(3000)]
    batch = {k: torch.from_numpy(np.stack([it[k] for it in items])) for k in items[0]}
    sets = np.stack([np.full((8, 4), v, np.float32) for v in (0.0, 0.5, -2.0)])
    sets[1, 3] = 7.0                                   # a set that differs by waypoint
    out = task.with_error_keys(batch, torch.Generator().manual_seed(0), sets)
    dy = (out["key_values"][:, 1:-1] - batch["key_values"][:, 1:-1]).numpy()
    match = np.abs(dy[:, None] - sets[None]).max(axis=(2, 3)) < 1e-4     # (B, 3)
    assert (match.sum(axis=1) == 1).all()
    np.testing.assert_allclose(match.mean(axis=0), 1 / 3, atol=0.04)
    torch.testing.assert_close(out["key_values"][:, [0, -1]], batch["key_values"][:, [0, -1]])
    torch.testing.assert_close(out["traj"], batch["traj"])
    t = out["key_times"]
    assert (t.diff(dim=1) > 0).all() and 0 < (t - batch["key_times"]).abs().max() <= 3
    with pytest.raises(ValueError, match=r"expected \(S, 8, 4\)"):
        task.with_error_keys(batch, torch.Generator(), sets[:, :4])


def test_eval_conditions_and_keys_from_upper():
    task = make_task()
    ev = task.eval_conditions(20)
    again = task.eval_conditions(20)
    for k in ev:
        np.testing.assert_array_equal(ev[k], again[k])
    assert not np.array_equal(task.eval_conditions(20, seed=7)["starts"], ev["starts"])
    assert ev["upper_cond"].shape == (20, 6) and ev["inpaint_mask"].shape == (20, 128, 4)
    assert np.all(np.linalg.norm(ev["goals"] - ev["starts"][:, :2], axis=-1) >= 1.0)
    np.testing.assert_array_equal(ev["reference"][:, 0], ev["starts"])
    np.testing.assert_array_equal(ev["reference"][:, -1, :2], ev["goals"])
    upper = ev["reference"][:, task.spec.times[1:-1]]
    keys = task.keys_from_upper(upper, ev)
    assert keys["key_times"].shape == (20, 10) and keys["key_times"].dtype == np.int64
    np.testing.assert_array_equal(keys["key_values"][:, 0], ev["starts"])
    np.testing.assert_array_equal(keys["key_values"][:, 1:-1], upper)
    np.testing.assert_array_equal(keys["key_values"][:, -1, :2], ev["goals"])
    assert np.isinf(keys["key_var"][:, -1, 2:]).all()
    # the held-out trajectories themselves are valid plans
    plans = task.make_plans(ev["reference"], ev, {"upper": upper})
    assert plans["success"].mean() >= 0.9
    assert plans["maze"].shape == () and str(plans["maze"]) == "umaze"


def test_nearest_calibration_and_the_datas_own_neighbour_error():
    """Hand-built: samples 0.1 off the window's own waypoints pick the window (truth share
    1, nearest error 0.1); the S = 2 nearest neighbours are 0.3 off the window (one in x,
    one in y), so the data's own error is 0.3; the far third neighbour is not among the S."""
    task = make_task()
    n_wp = task.spec.times.size - 2
    truth = np.zeros((3, n_wp, 4))
    truth[..., 0] = np.linspace(-1.0, 1.0, n_wp)
    truth[..., 1] = np.arange(3)[:, None] * 0.5
    samples = np.repeat(truth[:, None], 2, axis=1)
    samples[..., 0] += 0.1
    demos = np.repeat(truth[:, None], 3, axis=1)
    demos[:, 0, :, 0] += 0.3
    demos[:, 1, :, 1] -= 0.3
    demos[:, 2, :, :2] += 5.0
    metrics, calibration = task.nearest_calibration(samples, {"upper_target": truth}, demos)
    assert metrics["nearest_truth_share"] == 1.0
    assert metrics["nearest_pos_error"] == pytest.approx(0.1)
    assert metrics["data_pos_error"] == pytest.approx(0.3)
    np.testing.assert_allclose(np.asarray(calibration["key_var"])[1:-1, 0], 0.01)
