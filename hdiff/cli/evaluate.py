"""``hdiff-eval run=<MLflow run id | planner.pt> n_tasks=100``."""

from __future__ import annotations

import hydra
from omegaconf import DictConfig

from hdiff.cli import CONF_DIR


@hydra.main(config_path=str(CONF_DIR), config_name="eval", version_base="1.3")
def run(cfg: DictConfig) -> None:
    from pathlib import Path

    from hdiff.pipeline.evaluate_run import evaluate_and_log, load_with_upper

    planner = load_with_upper(str(cfg.run), cfg)
    train_run = None if Path(str(cfg.run)).suffix == ".pt" else str(cfg.run)
    cfg.experiment.eval.closed_loop = cfg.closed_loop
    evaluate_and_log(planner, cfg, train_run, int(cfg.n_tasks))


def main() -> None:
    run()
