from __future__ import annotations

import numpy as np
import pytest
import torch

from hdiff.tasks.kuka.keys import (
    bin_steps,
    contact_interval,
    contact_times,
    perturb_timing_and_values,
    select_targets,
    snap_flags,
    snap_pair,
    step_bin,
    uniform_shifts,
)
from hdiff.tasks.kuka.scene import BLOCK_SIZE


def test_bin_steps_are_bin_centres():
    steps = bin_steps(128, 10)
    np.testing.assert_array_equal(steps, [6, 19, 32, 44, 57, 70, 83, 96, 108, 121])
    np.testing.assert_array_equal(step_bin(steps, 128, 10), np.arange(10))
    assert step_bin(12, 128, 10) == 0 and step_bin(13, 128, 10) == 1


def test_contact_times_hand_built():
    f = np.zeros((5, 20))
    f[0, 4:9] = 1                 # clean
    f[1, 4:9], f[1, 12:15] = 1, 1  # second contact ignored
    f[2, :6] = 1                  # starts held: no 0->1 before 6 ... and none after
    f[3, 7:] = 1                  # never released
    f[4, :3], f[4, 10:13] = 1, 1  # starts held, then a proper contact
    g, r, found = contact_times(f)
    np.testing.assert_array_equal(g, [4, 4, -1, 7, 10])
    np.testing.assert_array_equal(r, [9, 9, -1, -1, 13])
    np.testing.assert_array_equal(found, [True, True, False, False, True])


def test_contact_interval_takes_the_longest_closed_run():
    f = np.zeros((5, 20))
    f[0, 4:9] = 1                  # clean: as contact_times
    f[1, 2], f[1, 6:14] = 1, 1     # a one-step blip before the grasp
    f[2, 4:9], f[2, 11] = 1, 1     # a blip after the release
    f[3, 7:] = 1                   # never released: no contact phase
    f[4, :3], f[4, 10:13] = 1, 1   # starts held (longest closed run 0..3), then 10..13
    g, r, found = contact_interval(f)
    np.testing.assert_array_equal(g, [4, 6, 4, -1, 0])
    np.testing.assert_array_equal(r, [9, 14, 9, -1, 3])
    np.testing.assert_array_equal(found, [True, True, True, False, True])
    clean = contact_times(f[:1])
    assert (clean[0][0], clean[1][0]) == (g[0], r[0])


def test_snap_flags_lands_on_bin_steps_and_falls_back():
    steps = bin_steps(128, 10)
    f = np.zeros((3, 128))
    f[0, 30:85] = 1      # bins 2 and 6
    f[1, 40:42] = 1      # release in the grasp bin: moves to the next bin
    tg, tr, fb = snap_flags(f, 128, 10, (2, 7))
    np.testing.assert_array_equal(tg, steps[[2, 3, 2]])
    np.testing.assert_array_equal(tr, steps[[6, 4, 7]])
    np.testing.assert_array_equal(fb, [False, False, True])


def test_snap_pair_orders_and_falls_back():
    g = np.array([30, 40, -1, 125])
    r = np.array([60, 42, -1, 127])
    bg, br = snap_pair(g, r, np.array([True, True, False, True]), 128, 10, (3, 7))
    np.testing.assert_array_equal(bg, [2, 3, 3, 8])
    np.testing.assert_array_equal(br, [4, 4, 7, 9])


def _scene(xyz):
    b = np.zeros((len(xyz), 7))
    b[:, :3], b[:, 6] = xyz, 1.0
    return b


def test_heuristics_hand_built_scenes():
    z = BLOCK_SIZE / 2
    flat = _scene([[0.6, 0, z], [0, 0.6, z], [-0.6, 0, z], [0, -0.6, z]])
    ee = np.array([0.0, 0.55, 0.4])
    # rule 2 on ties: lowest index is the release; rule 3: closest other block is grasped
    assert select_targets(flat, ee) == (1, 0)
    # rule 1: a held block is the grasp; the release excludes it
    assert select_targets(flat, ee, held=0) == (0, 1)
    # rule 2: the top of a stack is the highest block; rule 4: a covered block is skipped
    stack = _scene([[0.6, 0, z], [0, 0.6, z], [0, 0.6, 3 * z], [0, -0.6, z]])
    assert select_targets(stack, ee) == (0, 2)
    # a two-block stack 0 <- 1 on a third: release = its top (1); the closest block 0 is
    # covered by 1, so rule 4 moves on to the next closest (2)
    tower = _scene([[0, 0.6, 3 * z], [0, 0.6, 5 * z], [-0.6, 0, z], [0, -0.6, z]])
    assert select_targets(tower, np.array([0.0, 0.6, 0.5])) == (2, 1)
    with pytest.raises(ValueError, match="held block"):
        select_targets(flat, ee, held=7)


def test_rule4_skips_block_already_on_release():
    z = BLOCK_SIZE / 2
    # block 0 lies on block 1 and ties in height with block 2: release = 0 (lowest index);
    # the closest block 1 is the one under the release target (already stacked), so skip it
    b = _scene([[0.6, 0, 3 * z], [0.6, 0, z], [0, 0.6, 3 * z], [0, -0.6, z]])
    g, r = select_targets(b, np.array([0.6, 0.0, 0.4]))
    assert r == 0 and g not in (0, 1)


def test_perturbation_is_deterministic_and_keeps_order():
    n = 500
    times = torch.tensor([[0, 32, 83]] * n)
    values = torch.zeros(n, 3, 7)
    out = [perturb_timing_and_values(times, values, torch.Generator().manual_seed(0), 128,
                                     10, uniform_shifts(0.5, 2), 0.1) for _ in range(2)]
    torch.testing.assert_close(out[0][0], out[1][0])
    torch.testing.assert_close(out[0][1], out[1][1])
    t, v = out[0]
    steps = set(bin_steps(128, 10).tolist())
    assert set(t[:, 1:].flatten().tolist()) <= steps
    assert torch.all(t[:, 0] == 0) and torch.all(t[:, 1] < t[:, 2])
    changed = (t[:, 1:] != times[:, 1:]).float().mean()
    assert 0.3 < changed < 0.6  # about shift_prob, minus clamped/rejected shifts
    assert torch.all(v[:, 0] == 0)
    assert abs(v[:, 1:].std().item() - 0.1) < 0.01


def test_perturbation_draws_the_given_bin_shift_distribution():
    """Monte Carlo: with room on both sides, the bin shifts follow ``shift_probs``."""
    n = 20000
    times = torch.tensor([[0, 32, 96]] * n)   # bins 2 and 7: shifts of +-1 stay ordered
    probs = np.array([[0.1, 0.7, 0.2], [0.3, 0.6, 0.1]])
    t, _ = perturb_timing_and_values(times, torch.zeros(n, 3, 7), torch.Generator().manual_seed(3),
                                     128, 10, probs, np.zeros((2, 7)))
    shifts = step_bin(t[:, 1:].numpy(), 128, 10) - np.array([2, 7])
    freq = np.stack([np.bincount(shifts[:, j] + 1, minlength=3) / n for j in range(2)])
    np.testing.assert_allclose(freq, probs, atol=0.015)
    np.testing.assert_allclose(uniform_shifts(0.3, 1), [[0.15, 0.7, 0.15]] * 2)
