"""Shared fixtures of the KUKA tests: the task, a tiny dataset, evaluation tasks with
scripted (correct) plans."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from omegaconf import OmegaConf

from hdiff.tasks import get_task
from hdiff.tasks.kuka.demos import script_motion
from hdiff.tasks.kuka.scene import Scene

CONF = Path(__file__).resolve().parents[3] / "conf" / "task" / "kuka_stack.yaml"


@pytest.fixture(scope="session")
def task():
    return get_task(OmegaConf.load(CONF))


@pytest.fixture(scope="session")
def scene():
    s = Scene()
    yield s
    s.close()


@pytest.fixture(scope="session")
def data_dir(tmp_path_factory, task) -> Path:
    root = tmp_path_factory.mktemp("kuka_data")
    task.generate_dataset(root, 0, {"n_demos": 8, "workers": 1, "progress": False})
    return root


@pytest.fixture(scope="session")
def conditions(task):
    return task.eval_conditions(4, seed=7)


def scripted(task, scene, cond, blocks=None) -> tuple[np.ndarray, np.ndarray]:
    """Demo-script joints (B, H, 7) and flags (B, H) solving each evaluation task (for
    ``blocks`` when given, else the task's own layout)."""
    fast = replace(task.demo_cfg, slack=(0, 0), short_segment=(6, 6))
    blocks = cond["blocks"] if blocks is None else blocks
    joints, flags = [], []
    for i in range(len(cond["q0"])):
        s, reason = script_motion(scene, np.random.default_rng([0, i]), fast,
                                  blocks[i].astype(np.float64), cond["q0"][i].astype(np.float64),
                                  int(cond["grasp_block"][i]), int(cond["release_block"][i]))
        assert s is not None, reason
        joints.append(s.joints)
        flags.append(s.flags)
    return np.array(joints, np.float32), np.array(flags, np.float32)


@pytest.fixture(scope="session")
def script():
    return scripted


@pytest.fixture(scope="session")
def correct_plans(task, scene, conditions):
    joints, flags = scripted(task, scene, conditions)
    return task.make_plans(joints, conditions, {"upper": flags})
