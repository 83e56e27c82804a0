"""``hdiff-eval run=<MLflow run id | planner.pt> n_tasks=100 [upper_run=<id | planner.pt>]
[task_seed=S]``.

On a training run without a finished final evaluation this makes it (``hdiff.eval_kind =
final``, named by the training run's ``hdiff.eval_run``); on one that has it, a
re-evaluation (``hdiff.eval_kind = reeval``, run name ``<task>/<method>/reeval
<settings>``, e.g. ``planner.sample_steps=4``) that leaves the final one and the sweep
tables as they were. With ``upper_run`` a KeyCond/hgpmp lower level is evaluated with
another upper level: the evaluation is then a run of its own (tags ``hdiff.lower_run``,
``hdiff.upper_run``, ``hdiff.eval_kind = upper_pair``), never the training run's final
evaluation. ``task_seed=S`` plans validation tasks from a held-out stream of seed ``S``
instead of the fixed test tasks (a re-evaluation: choose settings there, report on the
test tasks).
"""

from __future__ import annotations

from omegaconf import DictConfig

from hdiff.cli.app import hydra_cli


@hydra_cli("eval")
def main(cfg: DictConfig) -> None:
    from hdiff.pipeline.evaluate_run import run_evaluation

    run_evaluation(cfg)
