"""Training callbacks: periodic evaluation on a fixed small task set (monitoring), the
training-efficiency points on the final evaluation's tasks (saved models, ``curve/*``),
the upper level's budget curve on held-out windows (``upper_curve/*``), Ctrl-C between
steps, ``last.ckpt`` for resuming, metrics at their own step after it, progress lines for
logs, and the fair share of the cores while other jobs come and go."""

from __future__ import annotations

import os
import signal
import sys
import threading
import time

import lightning as L

from hdiff.pipeline import fair_share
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


def curve_steps(total: int, points: int) -> list[int]:
    """``points`` checkpoints up to ``total`` steps, each twice the previous one:
    total / 2^(points-1), ..., total / 2, total (rounded, distinct, >= 1)."""
    if points < 1:
        return []
    return sorted({max(1, round(total / 2 ** k)) for k in range(points)})


class CurveCallback(L.Callback):
    """At each of ``steps`` (:func:`curve_steps`), save the model as
    ``<dir>/step_<k>.pt`` (a planner file, EMA weights included) and score it on the
    task's first ``n_tasks`` evaluation tasks, the final evaluation's tasks and sampler
    seed, so the last point equals the final evaluation; its scalar metrics go to MLflow
    as ``curve/<metric>`` at step k (the training-efficiency curves, issue 20)."""

    def __init__(self, steps: list[int], n_tasks: int, seed: int, closed_loop: bool,
                 dirpath, upper_ref: dict | None = None):
        from pathlib import Path

        self.steps, self.n_tasks, self.seed = set(steps), int(n_tasks), int(seed)
        self.closed_loop, self.dir, self.upper_ref = bool(closed_loop), Path(dirpath), upper_ref
        self.done: set[int] = set()

    def on_train_batch_start(self, trainer, module, *_args) -> None:
        """Step k's point is taken when batch k + 1 starts: the module's EMA update of
        step k runs after the callbacks' ``on_train_batch_end``."""
        self._point(trainer, module)

    def on_train_end(self, trainer, module) -> None:
        self._point(trainer, module)

    def _point(self, trainer, module) -> None:
        step = trainer.global_step
        if step not in self.steps or step in self.done or trainer.logger is None:
            return
        self.done.add(step)
        from hdiff.planners import checkpoints

        if trainer.is_global_zero:
            checkpoints.export(module, self.dir / f"step_{step}.pt", self.upper_ref)
        was_training = module.training
        module.eval()
        metrics = evaluate_point(module, self.n_tasks, self.seed, self.closed_loop)
        module.train(was_training)
        trainer.logger.log_metrics(metrics, step=step)


def evaluate_point(planner, n_tasks: int, seed: int, closed_loop: bool) -> dict[str, float]:
    """``curve/<metric>`` of ``planner`` on the task's first ``n_tasks`` evaluation tasks
    (the final evaluation's, with its sampler seed)."""
    task = planner.task
    conditions = task.eval_conditions(n_tasks, int(task.cfg.eval.seed))
    result = plan_tasks(planner, conditions, seed=seed)
    return {k.replace("eval/", "curve/", 1): v
            for k, v in metrics_of(planner, result, closed_loop=closed_loop).items()}


class UpperCurveCallback(L.Callback):
    """Every ``every`` optimiser steps and after the last, the upper level's held-out
    figures (:func:`hdiff.pipeline.upper_report.curve_metrics`: waypoint sets in a wall,
    polylines across one, position error against the straight line's ...) with the EMA
    weights, logged as ``upper_curve/<metric>`` at that step and printed: whether a
    budget was enough, from one run (``experiment.upper.report.every``)."""

    def __init__(self, every: int, data_dir, n_windows: int, samples_per_window: int,
                 seed: int):
        from pathlib import Path

        self.every, self.data_dir = int(every), Path(data_dir)
        self.n_windows, self.per_window = int(n_windows), int(samples_per_window)
        self.seed = int(seed)
        self.done: set[int] = set()

    def on_train_batch_start(self, trainer, module, *_args) -> None:
        """Step k's point is taken when batch k + 1 starts, after step k's EMA update."""
        if trainer.global_step % self.every == 0:
            self._point(trainer, module)

    def on_train_end(self, trainer, module) -> None:
        self._point(trainer, module)

    def _point(self, trainer, module) -> None:
        from hdiff.pipeline.upper_report import curve_metrics

        step = trainer.global_step
        if (step == 0 or step in self.done or trainer.logger is None
                or not trainer.is_global_zero):
            return
        self.done.add(step)
        was_training = module.training
        module.eval()
        metrics = curve_metrics(module, self.data_dir, self.n_windows, self.per_window,
                                self.seed)
        module.train(was_training)
        trainer.logger.log_metrics(metrics, step=step)
        print(f"[hdiff] upper level at step {step}, {self.n_windows} held-out windows: "
              + ", ".join(f"{k.split('/', 1)[1]}={v:.3g}" for k, v in metrics.items()),
              flush=True)


class StopBetweenSteps(L.Callback):
    """Ctrl-C stops training between two steps, once the last one is logged.

    Lightning steps the optimiser before it logs the step's metrics; a Ctrl-C in between
    (usually during the metric write) left a checkpoint one step past the last logged
    value, so that step was never logged.  The first Ctrl-C only asks to stop, and the
    next step start (or the end of training) raises ``KeyboardInterrupt``; a second
    Ctrl-C interrupts at once.
    """

    def __init__(self):
        self.requested = False
        self.previous = None

    def _request(self, _signum, _frame) -> None:
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True
        # os.write: a print here could re-enter a print the signal interrupted
        os.write(sys.stderr.fileno(),
                 b"\n[hdiff] Ctrl-C: stopping after this step (press again to stop at once)\n")

    def _restore(self) -> None:
        if self.previous is not None:
            signal.signal(signal.SIGINT, self.previous)
            self.previous = None

    def on_train_start(self, *_args) -> None:
        self.requested = False
        if threading.current_thread() is threading.main_thread():
            self.previous = signal.signal(signal.SIGINT, self._request)

    def on_train_batch_start(self, *_args) -> None:
        if self.requested:
            raise KeyboardInterrupt

    def on_train_end(self, *_args) -> None:
        self._restore()
        if self.requested:
            raise KeyboardInterrupt

    def on_exception(self, *_args) -> None:
        self._restore()


class StepAlignedLogging(L.Callback):
    """Log each step's metrics at that optimiser step, also after ``resume=true``.

    Lightning logs at its count of batches that stepped, and on restoring a checkpoint
    adds one to it, assuming the save happened in ``on_train_batch_end``.  The
    ``last.ckpt`` written on Ctrl-C is saved elsewhere, so after a resume the count ran
    one ahead: one step never logged and every later one logged a step late.  With one
    optimiser and no gradient accumulation that count is ``global_step`` by definition.
    """

    def on_train_batch_start(self, trainer: L.Trainer, *_args) -> None:
        trainer.fit_loop.epoch_loop._batches_that_stepped = trainer.global_step


class LastCheckpoint(L.Callback):
    """Keep ``<dir>/last.ckpt`` current: every ``every`` steps, on an exception (Ctrl-C
    included) and at the end.  Written to a temporary file first, so an interruption
    while saving never destroys the previous checkpoint.  On Ctrl-C it prints where the
    checkpoint is and ``resume_hint``, the command that continues the run."""

    def __init__(self, dirpath, every: int, resume_hint: str = ""):
        from pathlib import Path

        self.path = Path(dirpath).resolve() / "last.ckpt"
        self.every = int(every)
        self.resume_hint = resume_hint
        self._saved_at: int | None = None

    def _save(self, trainer: L.Trainer) -> None:
        tmp = self.path.with_suffix(".tmp")
        if trainer.is_global_zero:
            self.path.parent.mkdir(parents=True, exist_ok=True)
        trainer.save_checkpoint(tmp, weights_only=False)  # every DDP rank; rank 0 writes
        if trainer.is_global_zero:
            tmp.replace(self.path)
        self._saved_at = trainer.global_step

    def on_train_batch_start(self, trainer, *_args) -> None:
        """Step k's checkpoint is written when batch k starts, after Lightning has logged
        step k − 1's metrics (it logs after ``on_train_batch_end``): a kill right after
        the save then loses no metric that the resumed run would not log again."""
        step = trainer.global_step
        if self.every > 0 and step > 0 and step % self.every == 0 and step != self._saved_at:
            self._save(trainer)

    def on_exception(self, trainer, _module, exception: BaseException) -> None:
        self._save(trainer)
        if isinstance(exception, KeyboardInterrupt) and trainer.is_global_zero:
            print(f"[hdiff] interrupted at step {trainer.global_step}; saved {self.path}\n"
                  f"[hdiff] resume with: {self.resume_hint}", flush=True)

    def on_train_end(self, trainer, *_args) -> None:
        self._save(trainer)


class FairShare(L.Callback):
    """Every ``recheck_s`` seconds of training, resize torch's thread pool to the fair
    share of the cores among the live hdiff jobs (:mod:`hdiff.pipeline.fair_share`);
    used only when the user fixed no thread count."""

    def __init__(self, recheck_s: float = fair_share.RECHECK_S):
        self.recheck_s = float(recheck_s)
        self._next = 0.0

    def on_train_batch_start(self, *_args) -> None:
        now = time.monotonic()
        if now >= self._next:
            self._next = now + self.recheck_s
            fair_share.resize()


class LogProgress(L.Callback):
    """Plain progress lines for a log (no terminal, so no progress bar): one when training
    starts, then at least every ``every_s`` seconds and at the end, e.g.
    ``[hdiff] upper maze2d_umaze/hgpmp s0: step 1200/3000 (40%), 51.3 steps/s, ETA 35 s``.
    The rate is measured since this process started training (a resumed run included)."""

    def __init__(self, label: str, every_s: float = 20.0):
        self.label, self.every_s = label, float(every_s)
        self._t0 = self._next = 0.0
        self._step0 = 0

    def _line(self, text: str) -> None:
        print(f"[hdiff] {self.label}: {text}", flush=True)

    def on_train_start(self, trainer: L.Trainer, *_args) -> None:
        if not trainer.is_global_zero:
            return
        self._t0 = time.monotonic()
        self._next = self._t0 + self.every_s
        self._step0 = trainer.global_step
        start = f" from step {self._step0}" if self._step0 else ""
        self._line(f"training {trainer.max_steps} steps{start}, "
                   f"{fair_share.torch_threads()} torch threads")

    def on_train_batch_end(self, trainer: L.Trainer, *_args) -> None:
        now = time.monotonic()
        if trainer.is_global_zero and now >= self._next:
            self._next = now + self.every_s
            self._line(self.status(trainer.global_step, trainer.max_steps, now))

    def on_train_end(self, trainer: L.Trainer, *_args) -> None:
        if trainer.is_global_zero:
            seconds = time.monotonic() - self._t0
            self._line(f"done, step {trainer.global_step}/{trainer.max_steps} "
                       f"in {seconds:.0f} s")

    def status(self, step: int, total: int, now: float) -> str:
        """``step k/n (p%), r steps/s, ETA s``."""
        rate = (step - self._step0) / max(now - self._t0, 1e-9)
        eta = (total - step) / rate if rate > 0 else float("inf")
        return (f"step {step}/{total} ({100 * step / max(total, 1):.0f}%), "
                f"{rate:.1f} steps/s, ETA {eta:.0f} s, "
                f"{fair_share.torch_threads()} torch threads")
