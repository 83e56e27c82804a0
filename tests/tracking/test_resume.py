from __future__ import annotations

from hdiff.tracking import client, get_or_create_experiment
from hdiff.tracking.resume import ResumingMLFlowLogger


def test_resumed_logger_skips_steps_the_run_already_has(store: str) -> None:
    get_or_create_experiment("hdiff-resume", store)
    first = ResumingMLFlowLogger(experiment_name="hdiff-resume", tracking_uri=store)
    for step in range(5):
        first.log_metrics({"train/loss": float(step)}, step=step)
    run_id = first.run_id
    # restart from a checkpoint at step 3: steps 3 and 4 are replayed, 5 and 6 are new
    again = ResumingMLFlowLogger(experiment_name="hdiff-resume", tracking_uri=store, run_id=run_id)
    for step in range(3, 7):
        again.log_metrics({"train/loss": 10.0 + step, "eval/new": 1.0}, step=step)
    history = client(store).get_metric_history(run_id, "train/loss")
    assert sorted((m.step, m.value) for m in history) == [
        (0, 0.0),
        (1, 1.0),
        (2, 2.0),
        (3, 3.0),
        (4, 4.0),
        (5, 15.0),
        (6, 16.0),
    ]
    assert [m.step for m in client(store).get_metric_history(run_id, "eval/new")] == [3, 4, 5, 6]
