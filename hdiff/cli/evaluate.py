"""``hdiff-eval run=<MLflow run id | planner.pt> n_tasks=100 [upper_run=<id | planner.pt>]``.

With ``upper_run`` a KeyCond/hgpmp lower level is evaluated with another upper level: the
evaluation is then a run of its own (tags ``hdiff.lower_run``, ``hdiff.upper_run``), not
the training run's final evaluation, so the sweep tables keep the original pair.
"""

from __future__ import annotations

from omegaconf import DictConfig

from hdiff.cli.app import hydra_cli


@hydra_cli("eval")
def main(cfg: DictConfig) -> None:
    from hdiff.pipeline.evaluate_run import run_evaluation

    run_evaluation(cfg)
