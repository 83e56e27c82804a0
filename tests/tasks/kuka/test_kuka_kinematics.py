from __future__ import annotations

from pathlib import Path

import numpy as np
import pybullet as p
import pytest
import torch

from hdiff.tasks.kuka.kinematics import (
    EE_LINK,
    TOOL_OFFSET,
    ee_position,
    link_poses,
    load_chain,
)


def test_fk_matches_pybullet_on_random_configs(scene):
    chain = load_chain()
    rng = np.random.default_rng(0)
    qs = rng.uniform(chain.lower, chain.upper, size=(50, 7))
    ours32 = ee_position(torch.tensor(qs, dtype=torch.float32)).numpy()
    ours64 = link_poses(torch.tensor(qs)).numpy()
    for q, e32, poses in zip(qs, ours32, ours64, strict=True):
        scene.set_joints(q)
        for link in range(7):
            st = p.getLinkState(scene.robot, link, computeForwardKinematics=True,
                                physicsClientId=scene.client)
            np.testing.assert_allclose(poses[link + 1, :3, 3], st[4], atol=1e-5)
            rot = np.array(p.getMatrixFromQuaternion(st[5])).reshape(3, 3)
            np.testing.assert_allclose(poses[link + 1, :3, :3], rot, atol=1e-5)
        st = p.getLinkState(scene.robot, EE_LINK, computeForwardKinematics=True,
                            physicsClientId=scene.client)
        rot = np.array(p.getMatrixFromQuaternion(st[5])).reshape(3, 3)
        np.testing.assert_allclose(e32, np.array(st[4]) + TOOL_OFFSET * rot[:, 2], atol=1e-5)


def test_fk_gradient_matches_finite_differences():
    q = torch.tensor(np.random.default_rng(1).uniform(-1, 1, (3, 7)), requires_grad=True)
    assert torch.autograd.gradcheck(lambda x: ee_position(x), (q,), eps=1e-6, atol=1e-6)


def test_chain_parses_iiwa_limits():
    chain = load_chain()
    np.testing.assert_allclose(chain.upper[[0, 1, 6]], [2.96705972839, 2.09439510239,
                                                        3.05432619099])
    np.testing.assert_allclose(chain.lower, -chain.upper)


def test_wrong_urdf_is_rejected(tmp_path: Path):
    urdf = tmp_path / "one.urdf"
    urdf.write_text('<robot name="r"><link name="a"/><link name="b"/>'
                    '<joint name="j" type="revolute"><parent link="a"/><child link="b"/>'
                    '<origin xyz="0 0 0"/><axis xyz="0 0 1"/>'
                    '<limit lower="-1" upper="1"/></joint></robot>')
    with pytest.raises(ValueError, match="7 of the iiwa"):
        load_chain(urdf)
