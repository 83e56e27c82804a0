"""One final evaluation per training run (issue 22): ``hdiff-eval`` with other planner
settings on a trained run is a re-evaluation that leaves the training run, its sweep and
``hdiff-report`` / ``hdiff-replay`` on the final evaluation.

The real ``hdiff-train`` (in a sweep, at smoke scale) and ``hdiff-eval``; ``hdiff-report``
and ``hdiff-replay`` through their ``main`` functions, in this process."""

from __future__ import annotations

import csv

import pytest

from tests.cli.conftest import cli, common

SWEEP = "reeval_check"
SETTINGS = ["planner.sample_steps=2", "planner.eta=0.5"]   # smoke: 4 diffusion steps


@pytest.fixture(scope="module")
def reevaluated(tmp_path_factory) -> dict:
    """A diffuser trained in sweep ``SWEEP`` (with its final evaluation on 3 tasks), then
    re-evaluated on 2 tasks with 2 DDIM steps, in closed loop."""
    from mlflow import MlflowClient

    root = tmp_path_factory.mktemp("reeval")
    out = cli("hdiff-train", "experiment=smoke", "method=diffuser", "progress_bar=false",
              f"sweep={SWEEP}", *common(root))
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    store = f"sqlite:///{root / 'mlflow.db'}"
    mlc = MlflowClient(store)
    exp = mlc.get_experiment_by_name("hdiff").experiment_id
    (train,) = mlc.search_runs([exp], filter_string="tags.`hdiff.role` = 'lower'")
    train_id, final = train.info.run_id, train.data.tags["hdiff.eval_run"]
    again = cli("hdiff-eval", f"run={train_id}", "experiment=smoke", "n_tasks=2",
                "closed_loop=true", *SETTINGS, *common(root))
    assert again.returncode == 0, again.stdout[-3000:] + again.stderr[-3000:]
    (reeval,) = [r for r in mlc.search_runs([exp], filter_string="tags.`hdiff.role` = 'eval'")
                 if r.info.run_id != final]
    return {"root": root, "store": store, "mlc": mlc, "train": train_id, "final": final,
            "reeval": reeval}


def test_the_reevaluation_leaves_the_final_evaluation_and_the_sweep(reevaluated):
    mlc, train_id = reevaluated["mlc"], reevaluated["train"]
    assert mlc.get_run(train_id).data.tags["hdiff.eval_run"] == reevaluated["final"]
    final = mlc.get_run(reevaluated["final"])
    assert final.data.tags["hdiff.eval_kind"] == "final"
    assert final.data.tags["hdiff.sweep"] == SWEEP and final.info.run_name == (
        "maze2d_umaze/diffuser/eval")
    reeval = reevaluated["reeval"]
    tags = reeval.data.tags
    assert reeval.info.run_name == "maze2d_umaze/diffuser/reeval sample_steps=2 eta=0.5"
    assert (tags["hdiff.reeval_of"], tags["mlflow.parentRunId"]) == (train_id, train_id)
    assert not [k for k in tags if k.startswith("hdiff.sweep")]
    assert (tags["hdiff.sample_steps"], tags["hdiff.eta"], tags["hdiff.upper_steps"],
            tags["hdiff.select_n"], tags["hdiff.n_tasks"]) == ("2", "0.5", "full", "off", "2")


def test_the_report_reads_the_final_evaluation_in_every_table(reevaluated, tmp_path, capsys):
    from analysis.cli import main
    from analysis.runs import load_runs

    out = tmp_path / "report"
    main(["--sweep", SWEEP, "--tracking-uri", reevaluated["store"], "--out", str(out)])
    assert "1/1 jobs finished" in capsys.readouterr().out
    with (out / "runs.csv").open() as fh:
        (row,) = csv.DictReader(fh)
    assert row["eval_run_id"] == reevaluated["final"]
    assert (row["eval_kind"], row["eval_settings"]) == ("final", "full chain")
    reads = "(hdiff.eval_kind=final; re-evaluations and other upper levels are not read; a " \
            "+select<N> row reads the selection evaluation); sampler: full chain (1 of 1)."
    for name in ("table1", "diagnostics", "table2", "ablations"):
        assert reads in (out / f"{name}.md").read_text(), name
    (line,) = [r for r in (out / "table1.md").read_text().splitlines()
               if r.startswith("| Maze2D U-Maze | Diffuser |")]
    assert line.split(" | ")[2].endswith("/3")       # k/n of the final evaluation's 3 tasks
    assert not (out / "closed_loop.md").exists()      # only the re-evaluation ran closed loop
    texts = [p.read_text() for p in out.iterdir() if p.suffix in {".md", ".tex", ".csv"}]
    assert not [t for t in texts if reevaluated["reeval"].info.run_id in t]
    everything = load_runs(reevaluated["store"], experiment="hdiff")
    assert [job.eval_run_id for job in everything.jobs] == [reevaluated["final"]]


def test_replay_shows_the_final_evaluation_unless_named_another(reevaluated, tmp_path,
                                                                capsys):
    from hdiff.cli.replay import main

    where = ["--tracking-uri", reevaluated["store"], "--dest", str(tmp_path), "--print-only"]
    final, reeval = reevaluated["final"], reevaluated["reeval"].info.run_id
    assert main([reevaluated["train"], *where]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].endswith(f"replaying its evaluation run {final}")
    assert lines[1] == f"recording: {tmp_path / final / 'rollouts.rrd'}"
    assert main([reeval, *where]) == 0
    assert f"recording: {tmp_path / reeval / 'rollouts.rrd'}" in capsys.readouterr().out


def test_hdiff_eval_makes_the_final_evaluation_until_one_finished(reevaluated):
    """No evaluation, a failed one or a deleted one: final; a finished one: reeval."""
    from hdiff.pipeline.evaluate_run import evaluation_kind

    mlc, store = reevaluated["mlc"], reevaluated["store"]
    exp = mlc.create_experiment("kinds")
    train = mlc.create_run(exp).info.run_id
    assert evaluation_kind(train, store) == "final"
    for status, kind in (("FAILED", "final"), ("FINISHED", "reeval")):
        ev = mlc.create_run(exp).info.run_id
        mlc.set_terminated(ev, status)
        mlc.set_tag(train, "hdiff.eval_run", ev)
        assert evaluation_kind(train, store) == kind, status
    mlc.delete_run(ev)
    assert evaluation_kind(train, store) == "final"
    assert evaluation_kind(None, store) == "final"


def test_names_and_inherited_tags_by_kind():
    from types import SimpleNamespace

    from hdiff.pipeline.evaluate_run import (
        SAMPLER_DEFAULTS,
        inherited_tags,
        run_name,
        settings_label,
    )

    parent = SimpleNamespace(data=SimpleNamespace(tags={
        "hdiff.seed": "1", "hdiff.sweep": "t1", "hdiff.sweep.t1": "1", "hdiff.eval_run": "e",
        "hdiff.upper_run": "u"}))
    assert inherited_tags(parent, "final") == {"hdiff.seed": "1", "hdiff.sweep": "t1",
                                               "hdiff.sweep.t1": "1", "hdiff.upper_run": "u"}
    assert inherited_tags(parent, "reeval") == {"hdiff.seed": "1", "hdiff.upper_run": "u"}
    few = {**SAMPLER_DEFAULTS, "sample_steps": 4, "upper_steps": 4, "select_n": 8}
    assert settings_label(SAMPLER_DEFAULTS) == "full chain"
    assert settings_label(few) == "sample_steps=4 upper_steps=4 select_n=8"
    tags = {"hdiff.task": "maze2d_umaze", "hdiff.method": "hgpmp", "hdiff.upper_run": "u",
            "hdiff.eval_settings": "full chain"}
    assert [run_name({**tags, "hdiff.eval_kind": kind})
            for kind in ("final", "reeval", "upper_pair")] == [
        "maze2d_umaze/hgpmp/eval", "maze2d_umaze/hgpmp/reeval full chain",
        "maze2d_umaze/hgpmp/upper_pair upper_run=u full chain"]


def test_validation_tasks_are_a_reevaluation_on_another_held_out_stream(reevaluated):
    """``task_seed``: the same planner on another held-out stream's tasks, a re-evaluation
    named and tagged by the seed; never a final evaluation; the training data's seed is
    refused."""
    import numpy as np

    mlc, root, train_id = reevaluated["mlc"], reevaluated["root"], reevaluated["train"]
    model = root / "runs" / train_id / "planner.pt"
    out = cli("hdiff-eval", f"run={train_id}", "experiment=smoke", "n_tasks=2", "task_seed=3000",
              "closed_loop=false", *common(root))
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    exp = mlc.get_experiment_by_name("hdiff").experiment_id
    (val,) = mlc.search_runs([exp], filter_string="tags.`hdiff.task_seed` = '3000'")
    assert val.info.run_name == "maze2d_umaze/diffuser/reeval task_seed=3000"
    assert (val.data.tags["hdiff.eval_kind"], val.data.tags["hdiff.reeval_of"]) == (
        "reeval", train_id)
    assert mlc.get_run(train_id).data.tags["hdiff.eval_run"] == reevaluated["final"]
    assert reevaluated["reeval"].data.tags["hdiff.task_seed"] == "test"

    def starts(run_id):
        with np.load(root / "runs" / run_id / "plans.npz") as plans:
            return plans["starts"][:2]
    assert not np.allclose(starts(val.info.run_id), starts(reevaluated["final"]))

    refused = cli("hdiff-eval", f"run={model}", "experiment=smoke", "n_tasks=2",
                  "task_seed=3000", "closed_loop=false", *common(root))
    assert refused.returncode != 0
    assert "never a run's final or selection evaluation" in refused.stdout + refused.stderr
    data_seed = cli("hdiff-eval", f"run={train_id}", "experiment=smoke", "n_tasks=2",
                    "task_seed=0", "closed_loop=false", *common(root))
    assert data_seed.returncode != 0
    assert "task_seed=0 is the seed of maze2d_umaze's training data" in (
        data_seed.stdout + data_seed.stderr)
