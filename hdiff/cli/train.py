"""``hdiff-train task=maze2d_umaze method=hgpmp experiment=cpu seed=0``."""

from __future__ import annotations

import hydra
from omegaconf import DictConfig

from hdiff.cli import CONF_DIR


@hydra.main(config_path=str(CONF_DIR), config_name="train", version_base="1.3")
def run(cfg: DictConfig) -> None:
    from hdiff.pipeline.train import run_training

    out = run_training(cfg)
    print(f"[hdiff] training run {out['train_run_id']}, model {out['model']}")


def main() -> None:
    run()
