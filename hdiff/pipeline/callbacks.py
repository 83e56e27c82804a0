"""Training callbacks: periodic evaluation on a fixed small task set (the paper's curves)."""

from __future__ import annotations

import lightning as L

from hdiff.pipeline.evaluate import metrics_of, plan_tasks


class EvalCallback(L.Callback):
    """Every ``every`` optimiser steps (and after the last), plan the first ``n_tasks``
    evaluation tasks with the EMA weights and log ``eval/success_rate``,
    ``eval/roughness``, ``eval/velocity_mae`` … at that step."""

    def __init__(self, every: int, n_tasks: int, seed: int):
        self.every, self.n_tasks, self.seed = int(every), int(n_tasks), int(seed)
        self.conditions = None
        self.last_step = -1

    def _evaluate(self, trainer: L.Trainer, module) -> None:
        step = trainer.global_step
        if step == self.last_step or trainer.logger is None:
            return
        self.last_step = step
        if self.conditions is None:
            self.conditions = module.task.eval_conditions(self.n_tasks, self.seed)
        was_training = module.training
        module.eval()
        result = plan_tasks(module, self.conditions, seed=self.seed)
        module.train(was_training)
        trainer.logger.log_metrics(metrics_of(module, result), step=step)

    def on_train_batch_end(self, trainer, module, *_args) -> None:
        if self.every > 0 and trainer.global_step % self.every == 0:
            self._evaluate(trainer, module)

    def on_train_end(self, trainer, module) -> None:
        self._evaluate(trainer, module)


class LastCheckpoint(L.Callback):
    """Keep ``<dir>/last.ckpt`` current: every ``every`` steps, on an exception (Ctrl-C
    included) and at the end.  Written to a temporary file first, so an interruption
    while saving never destroys the previous checkpoint."""

    def __init__(self, dirpath, every: int):
        from pathlib import Path

        self.path = Path(dirpath) / "last.ckpt"
        self.every = int(every)

    def _save(self, trainer: L.Trainer) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        tmp = self.path.with_suffix(".tmp")
        trainer.save_checkpoint(tmp, weights_only=False)
        tmp.replace(self.path)

    def on_train_batch_end(self, trainer, *_args) -> None:
        if self.every > 0 and trainer.global_step % self.every == 0:
            self._save(trainer)

    def on_exception(self, trainer, *_args) -> None:
        self._save(trainer)

    def on_train_end(self, trainer, *_args) -> None:
        self._save(trainer)
