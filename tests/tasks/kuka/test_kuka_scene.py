from __future__ import annotations

import math

import numpy as np

from hdiff.tasks.kuka.demos import DemoConfig, key_configs, sample_layout, sample_q0
from hdiff.tasks.kuka.scene import BLOCK_SIZE, is_on_top, rest_pose


def test_ik_reaches_targets_within_limits(scene):
    cfg = DemoConfig()
    rng = np.random.default_rng(3)
    errors = []
    for _ in range(10):
        blocks = sample_layout(rng, cfg)
        scene.reset(rest_pose(0.0), blocks)
        for target in blocks[:, :3] + [0.0, 0.0, 0.05]:
            az = math.atan2(target[1], target[0])
            q, err = scene.ik(target, az + math.pi, rest_pose(az))
            assert np.all(q >= scene.lower) and np.all(q <= scene.upper)
            tool, rot = scene.ee_pose()
            np.testing.assert_allclose(tool, target, atol=5e-3)
            assert rot[2, 2] < -0.99  # tool points down
            errors.append(err)
    assert np.median(errors) < 2e-3


def test_key_configs_depend_only_on_blocks(scene):
    blocks = sample_layout(np.random.default_rng(5), DemoConfig())
    scene.set_joints(np.full(7, 0.3))
    a = key_configs(scene, blocks, 0, 1, 0.01)
    scene.set_joints(np.full(7, -0.7))
    b = key_configs(scene, blocks, 0, 1, 0.01)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])


def test_random_start_is_collision_free_and_high(scene):
    cfg = DemoConfig()
    rng = np.random.default_rng(11)
    for _ in range(5):
        blocks = sample_layout(rng, cfg)
        q0 = sample_q0(rng, scene, blocks, cfg)
        assert q0 is not None
        assert np.all(q0 >= scene.lower) and np.all(q0 <= scene.upper)
        scene.reset(q0, blocks)
        assert not scene.in_collision()
        assert scene.ee_pose()[0][2] >= cfg.q0_min_height


def test_layout_keeps_blocks_apart():
    cfg = DemoConfig(prestack_prob=0.0)
    for seed in range(20):
        b = sample_layout(np.random.default_rng(seed), cfg)
        d = np.linalg.norm(b[:, None, :2] - b[None, :, :2], axis=-1) + np.eye(4)
        assert d.min() >= cfg.min_block_dist
        r = np.linalg.norm(b[:, :2], axis=-1)
        assert np.all((r >= 0.5) & (r <= 0.7))


def test_is_on_top_hand_cases():
    base = np.array([0.5, 0.0, BLOCK_SIZE / 2, 0, 0, 0, 1])
    on = base + [0.005, 0.0, BLOCK_SIZE, 0, 0, 0, 0]
    beside = base + [0.06, 0.0, 0.0, 0, 0, 0, 0]
    floating = base + [0.0, 0.0, 2 * BLOCK_SIZE, 0, 0, 0, 0]
    assert is_on_top(on, base)
    assert not is_on_top(base, on)
    assert not is_on_top(beside, base)
    assert not is_on_top(floating, base)
