"""``extend_upper=true``: a new upper level continues a shorter finished one.

With a constant rate (``experiment.upper.lr_schedule=constant``) an upper level trained for
k steps is the first k steps of the same config at K > k steps: same network, seed,
batches and rate.  So a budget study need not start over: a new upper-level run (one that
is neither reused nor resumed; :func:`hdiff.pipeline.train.identity`) looks for the finished
upper level of the same task, seed and scale whose identity is its own at fewer steps,
restores that run's ``last.ckpt`` (weights, EMA, optimiser, step count) and trains on to K.

The result is a run of its own, with the K-step identity, tagged ``hdiff.extends = <source
run id>``; the source stays as it was.  The source's training history (its points at steps
0 .. k-1: loss, epoch, the held-out curve ``upper_curve/*``) is copied in, so the run reads
as one K-step curve.  When k is a step of the held-out curve, its point at k is taken again
from the restored weights: the source's figures, a check that the restore is exact.  The
after-training report (metrics logged only at step 0) is the extension's own.  Only the
data order after step k differs from a K-step run from scratch, as after any
``resume=true``.  A cosine rate depends on K, so such a run has no shorter twin and trains
from scratch.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from hdiff.tracking import TAG, client, retry_locked

#: the tag naming the run an extension continued
EXTENDS = f"{TAG}extends"


def shorter_twin(uri: str, experiment_id: str, tags: dict[str, str], steps: int,
                 identity_at: Callable[[int], str], runs_dir: Path
                 ) -> tuple[Any, Path] | None:
    """The finished run with ``tags`` (task, seed, scale, role) whose identity is
    ``identity_at(its steps)`` for the most steps below ``steps``, and its ``last.ckpt``;
    None if there is none."""
    query = " and ".join(f"tags.`{k}` = '{v}'" for k, v in tags.items())
    runs = retry_locked(lambda: client(uri).search_runs(
        [experiment_id], filter_string=f"{query} and attributes.status = 'FINISHED'"))
    best = None
    for run in runs:
        k = run.data.params.get("experiment.upper.steps")
        if k is None or not 0 < int(k) < steps:
            continue
        if run.data.tags.get(f"{TAG}config_hash") != identity_at(int(k)):
            continue
        last = runs_dir / run.info.run_id / "checkpoints" / "last.ckpt"
        if last.is_file() and (best is None or int(k) > best[2]):
            best = (run, last, int(k))
    return None if best is None else best[:2]


def copy_history(uri: str, source: str, run_id: str, before: int) -> int:
    """Log ``source``'s training history, its metric points at steps below ``before``,
    into ``run_id`` at their steps and times (a metric logged only at step 0, the
    after-training report, is left out), in batches of 1000 (MLflow's limit); returns
    how many."""
    mlc = client(uri)
    keys = retry_locked(lambda: mlc.get_run(source)).data.metrics
    points = []
    for key in keys:
        history = retry_locked(lambda key=key: mlc.get_metric_history(source, key))
        if any(m.step > 0 for m in history):
            points += [m for m in history if m.step < before]
    for start in range(0, len(points), 1000):
        chunk = points[start:start + 1000]
        retry_locked(lambda chunk=chunk: mlc.log_batch(run_id, metrics=chunk))
    return len(points)
