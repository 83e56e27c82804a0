"""Resuming an MLflow run without logging any metric step twice.

After an interruption, training restarts from the last checkpoint, which may be older
than the last logged metric.  :class:`ResumingMLFlowLogger` reads the run's metric
histories once and drops any metric whose step is not past what the run already has.

Its run's lifecycle: a run stopped by Ctrl-C (which ``resume=true`` continues) ends
``KILLED``, not ``FAILED``; a resumed run is ``RUNNING`` again until it ends.
"""

from __future__ import annotations

import sys
from collections.abc import Mapping

from lightning.pytorch.loggers import MLFlowLogger

from hdiff.tracking.store import retry_locked


class ResumingMLFlowLogger(MLFlowLogger):
    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._seen: dict[str, int] | None = None
        if kwargs.get("run_id") is not None:   # resumed: it runs again
            retry_locked(lambda: self.experiment.update_run(self.run_id, status="RUNNING"))

    def finalize(self, status: str = "success") -> None:
        """As MLflow's logger; a failure that is a Ctrl-C (Lightning finalizes inside its
        ``except KeyboardInterrupt``) ends the run ``KILLED``."""
        if status == "failed" and isinstance(sys.exc_info()[1], KeyboardInterrupt):
            status = "KILLED"
        retry_locked(lambda: super(ResumingMLFlowLogger, self).finalize(status))

    def _last_steps(self) -> dict[str, int]:
        if self._seen is None:
            mlc, run_id = self.experiment, self.run_id
            keys = retry_locked(lambda: mlc.get_run(run_id)).data.metrics.keys()
            self._seen = {
                k: max(
                    (m.step for m in retry_locked(lambda k=k: mlc.get_metric_history(run_id, k))),
                    default=-1,
                )
                for k in keys
            }
        return self._seen

    def log_metrics(self, metrics: Mapping[str, float], step: int | None = None) -> None:
        seen = self._last_steps()
        fresh = {k: v for k, v in metrics.items() if step is None or step > seen.get(k, -1)}
        if fresh:
            retry_locked(lambda: super(ResumingMLFlowLogger, self).log_metrics(fresh, step))
