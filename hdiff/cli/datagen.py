"""``hdiff-datagen task=<name> [seed=0] [data_dir=data] [n_steps=...|n_demos=...]``."""

from __future__ import annotations

from pathlib import Path

import hydra
from omegaconf import DictConfig, OmegaConf

from hdiff.cli import CONF_DIR
from hdiff.tasks import get_task


@hydra.main(config_path=str(CONF_DIR), config_name="datagen", version_base="1.3")
def run(cfg: DictConfig) -> None:
    task = get_task(cfg.task)
    given = OmegaConf.to_container(cfg.overrides, resolve=True)
    overrides = {k: v for k, v in given.items() if v is not None}
    bad = {k: v for k, v in overrides.items() if int(v) < 1}
    if bad:
        raise ValueError(f"hdiff-datagen: {', '.join(f'{k}={v}' for k, v in bad.items())} must "
                         "be >= 1 (omit it to use the task config's default).")
    path = task.generate_dataset(Path(cfg.data_dir), int(cfg.seed), overrides)
    print(f"dataset written to {path}")


def main() -> None:
    run()
