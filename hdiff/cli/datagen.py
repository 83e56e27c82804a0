"""``hdiff-datagen task=<name> [seed=0] [data_dir=data] [n_steps=...|n_demos=...]``."""

from __future__ import annotations

from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from hdiff.cli.app import hydra_cli


@hydra_cli("datagen")
def main(cfg: DictConfig) -> None:
    from hdiff.tasks import get_task

    given = OmegaConf.to_container(cfg.overrides, resolve=True)
    overrides = {k: v for k, v in given.items() if v is not None}
    bad = {k: v for k, v in overrides.items() if int(v) < 1}
    if bad:
        raise ValueError(f"hdiff-datagen: {', '.join(f'{k}={v}' for k, v in bad.items())} must "
                         "be >= 1 (omit it to use the task config's default).")
    task = get_task(cfg.task)
    path = task.generate_dataset(Path(cfg.data_dir), int(cfg.seed), overrides)
    print(f"dataset written to {Path(path).resolve()}")
