"""Which evaluation a training run's job reads: its final one, never a re-evaluation or an
evaluation with another upper level, whatever tags those carry (issue 22)."""

from __future__ import annotations

from types import SimpleNamespace

from analysis.runs import READS, RunSet, jobs_from_runs

BASE = {"hdiff.task": "maze2d_umaze", "hdiff.method": "hgpmp", "hdiff.seed": "0",
        "hdiff.scale": "smoke", "hdiff.sweep": "t1", "hdiff.sweep.t1": "1"}


def run(run_id, start, tags, status="FINISHED", success=0.5):
    info = SimpleNamespace(run_id=run_id, start_time=start, status=status)
    return SimpleNamespace(info=info, data=SimpleNamespace(
        tags={**BASE, **tags}, params={"experiment.eval.final_tasks": "3"},
        metrics={"eval/success_rate": success}))


def train(eval_run):
    return run("train", 1, {"hdiff.role": "lower", "hdiff.eval_run": eval_run})


def evaluation(run_id, start, kind=None, status="FINISHED", success=0.5, **tags):
    tags = {"hdiff.role": "eval", "mlflow.parentRunId": "train", **tags}
    if kind is not None:
        tags["hdiff.eval_kind"] = kind
    return run(run_id, start, tags, status, success)


def only_job(runs):
    (job,) = jobs_from_runs(runs)
    return job


def test_a_newer_reevaluation_with_sweep_tags_is_never_paired():
    final = evaluation("final", 2, "final", success=1 / 3, **{"hdiff.n_tasks": "3"})
    reeval = evaluation("reeval", 3, "reeval", success=0.19, **{"hdiff.n_tasks": "100"})
    job = only_job([train("final"), final, reeval])
    assert (job.eval_run_id, job.eval_kind, job.trials) == ("final", "final", 3)
    job = only_job([train("reeval"), reeval, final])         # even if the training run named it
    assert job.eval_run_id == "final"


def test_runs_made_before_the_kinds_pair_with_their_first_finished_evaluation():
    """An old hdiff-eval re-run overwrote hdiff.eval_run and copied the sweep tags."""
    failed = evaluation("failed", 2, status="FAILED")
    final, reeval = evaluation("final", 3), evaluation("reeval", 4)
    assert only_job([train("reeval"), reeval, final, failed]).eval_run_id == "final"
    assert only_job([train("reeval"), reeval, final]).eval_kind == "untagged"


def test_a_failed_final_gives_way_to_the_finished_one():
    runs = [train("again"), evaluation("failed", 2, "final", status="FAILED"),
            evaluation("again", 3, "final"), evaluation("reeval", 4, "reeval")]
    assert only_job(runs).eval_run_id == "again"


def test_only_final_evaluations_without_a_training_run_are_jobs():
    """A model file's evaluation is a job of its own; another upper level's is not, with
    or without its kind, and neither is a re-evaluation whose training run is elsewhere."""
    alone = {"mlflow.parentRunId": "elsewhere"}
    runs = [evaluation("file", 2, "final", **alone),
            evaluation("pair", 3, "upper_pair", **alone, **{"hdiff.lower_run": "x"}),
            evaluation("old_pair", 4, **alone, **{"hdiff.lower_run": "x"}),
            evaluation("reeval", 5, "reeval", **alone)]
    assert [job.eval_run_id for job in jobs_from_runs(runs)] == ["file"]


def test_the_evaluation_note_names_what_the_tables_read():
    tags = {"hdiff.eval_settings": "sample_steps=8"}
    runs = [train("final"), evaluation("final", 2, "final"),
            evaluation("reeval", 3, "reeval", **tags)]
    one = RunSet("sqlite://", "test", jobs_from_runs(runs), ["maze2d_umaze"], ["hgpmp"], ["0"])
    assert one.evaluation_note() == f"Evaluation: {READS}; sampler: full chain (1 of 1)."
    few = evaluation("few", 4, "final", **tags, **{"mlflow.parentRunId": "other",
                                                    "hdiff.seed": "1"})
    two = RunSet("sqlite://", "test", jobs_from_runs([*runs, few]), ["maze2d_umaze"],
                 ["hgpmp"], ["0", "1"])
    assert two.evaluation_note().endswith(
        "sampler: full chain (1 of 2); sample_steps=8: maze2d_umaze/hgpmp/s1 (few).")


def test_every_report_table_says_which_evaluation_it_read(store, tmp_path):
    """The synthetic store's runs predate the kinds: untagged, full chain."""
    import csv

    from analysis.report import build_report
    from analysis.runs import load_runs

    report = build_report(load_runs(store.uri, sweep="t1"), tmp_path,
                          ["table1", "table2", "ablations"])
    assert set(report.tables) == {"table1", "diagnostics", "closed_loop", "executed",
                                  "kuka_reach", "maze_failures", "table2", "ablations",
                                  "missing"}
    for name, table in report.tables.items():
        read = [n for n in table.notes if n.startswith("Evaluation:")]
        assert read == ([] if name == "missing" else
                        [f"Evaluation: {READS}; sampler: full chain (9 of 9)."]), name
    with (tmp_path / "runs.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert {(r["eval_kind"], r["eval_settings"]) for r in rows} == {("untagged", "full chain")}
