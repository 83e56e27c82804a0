from __future__ import annotations

import warnings
from pathlib import Path

import pytest
from omegaconf import OmegaConf

from hdiff.cli import CONF_DIR
from hdiff.tasks import get_task

SMALL_STEPS = 20_000


def make_task(maze: str = "umaze", **overrides):
    cfg = OmegaConf.load(CONF_DIR / "task" / f"maze2d_{maze}.yaml")
    cfg.datagen.n_steps = SMALL_STEPS
    for key, value in overrides.items():
        OmegaConf.update(cfg, key, value)
    return get_task(cfg)


@pytest.fixture(scope="session")
def small_data(tmp_path_factory) -> tuple[object, Path]:
    """A 20k-step umaze dataset, generated once for the whole folder."""
    data_dir = tmp_path_factory.mktemp("maze2d_data")
    task = make_task()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        task.generate_dataset(data_dir, 0, {"n_steps": SMALL_STEPS, "workers": 1})
    return task, data_dir
