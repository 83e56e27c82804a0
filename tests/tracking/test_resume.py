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


def test_a_ctrl_c_ends_the_run_killed_and_a_resume_runs_it_again(store: str) -> None:
    get_or_create_experiment("hdiff-resume", store)
    first = ResumingMLFlowLogger(experiment_name="hdiff-resume", tracking_uri=store)
    first.log_metrics({"train/loss": 1.0}, step=0)
    try:
        raise KeyboardInterrupt
    except KeyboardInterrupt:   # Lightning finalizes inside its except clause
        first.finalize("failed")
    assert client(store).get_run(first.run_id).info.status == "KILLED"
    again = ResumingMLFlowLogger(experiment_name="hdiff-resume", tracking_uri=store,
                                 run_id=first.run_id)
    assert client(store).get_run(first.run_id).info.status == "RUNNING"
    again.finalize("success")
    assert client(store).get_run(first.run_id).info.status == "FINISHED"
    other = ResumingMLFlowLogger(experiment_name="hdiff-resume", tracking_uri=store)
    other.log_metrics({"train/loss": 1.0}, step=0)
    try:
        raise ValueError("NaN loss")
    except ValueError:
        other.finalize("failed")
    assert client(store).get_run(other.run_id).info.status == "FAILED"
