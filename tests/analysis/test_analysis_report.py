"""Curves, qualitative figures, the report folder and the CLI on the synthetic store."""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest

from analysis.cli import main
from analysis.curves import collect_curves, mean_curve, plot_training_efficiency
from analysis.qualitative import chain_columns, load_chain, read_chain
from analysis.report import build_report
from analysis.runs import load_runs
from tests.analysis.conftest import CHAIN, DATASET_AR, STEPS, roughness_curve, success_curve

T975_2 = 4.302652729911275


@pytest.fixture(scope="module")
def t1(store):
    return load_runs(store.uri, sweep="t1")


def test_mean_curve_by_step():
    c = mean_curve("t", "m", "eval/roughness", [[(0, 1.0), (10, 2.0)], [(0, 3.0)]])
    assert list(c.steps) == [0, 10] and list(c.mean) == [2.0, 2.0] and list(c.n) == [2, 1]
    assert (c.low[1], c.high[1]) == (2.0, 2.0)


def test_curves_known_values(t1):
    curves, dataset_ar = collect_curves(t1)
    assert dataset_ar == pytest.approx(DATASET_AR)
    ar = next(c for c in curves if (c.task, c.method, c.metric)
              == ("maze2d_umaze", "diffuser", "eval/roughness"))
    assert list(ar.steps) == STEPS
    expect = [np.mean([roughness_curve("diffuser", s)[k] for s in range(3)]) for k in range(3)]
    assert ar.mean == pytest.approx(expect)
    assert (ar.high - ar.mean) == pytest.approx([T975_2 * 0.01 / math.sqrt(3)] * 3)
    # kuka/diffuser seed 2 is still training: its curve counts, so 3 seeds per step
    sr = next(c for c in curves if (c.task, c.method, c.metric)
              == ("kuka_stack", "diffuser", "eval/success_rate"))
    assert list(sr.n) == [3, 3, 3]
    assert sr.mean[-1] == pytest.approx(np.mean([success_curve("diffuser", s)[-1]
                                                 for s in range(3)]))


def test_curves_figure_png_and_pdf(t1, tmp_path):
    curves, dataset_ar = collect_curves(t1)
    paths = plot_training_efficiency(curves, dataset_ar, tmp_path / "eff")
    assert [p.name for p in paths] == ["eff.png", "eff.pdf"]
    assert paths[0].read_bytes()[:4] == b"\x89PNG" and paths[1].read_bytes()[:4] == b"%PDF"
    with pytest.raises(ValueError, match="eval.every"):
        plot_training_efficiency([], {}, tmp_path / "none")


def test_read_chain_roundtrip(t1, tmp_path):
    job = t1.cells()[("maze2d_umaze", "hgpmp", "0")]
    steps, chain = load_chain(t1.tracking_uri, job.eval_run_id, tmp_path)
    assert list(steps) == list(range(len(CHAIN)))
    np.testing.assert_array_equal(chain, CHAIN)
    assert chain_columns(65, 5) == [0, 16, 32, 48, 64]
    with pytest.raises(FileNotFoundError, match="rollouts.rrd"):
        read_chain(tmp_path / "absent.rrd")


def test_report_folder(t1, tmp_path):
    report = build_report(t1, tmp_path / "out")
    names = {p.name for p in report.files}
    for stem in ("table1", "closed_loop", "executed", "kuka_reach", "maze_failures", "table2",
                 "ablations", "missing"):
        assert {f"{stem}.md", f"{stem}.tex"} <= names
    for stem in ("monitor_curves", "velocity_consistency_maze2d_umaze",
                 "samples_maze2d_umaze", "denoising_maze2d_umaze", "samples_kuka_stack"):
        assert {f"{stem}.png", f"{stem}.pdf"} <= names
    assert "denoising_kuka_stack.png" not in names  # the KUKA evaluations logged no chain
    assert any("kuka_stack/diffuser: no denoising chain" in n for n in report.notes)
    assert all(p.is_file() for p in report.files)
    index = (tmp_path / "out" / "report.md").read_text()
    assert "9 of 12 expected jobs finished" in index
    assert "| KUKA stacking | Hierarchical GPMP | 2 | not started | — | — |" in index
    assert "![monitor_curves](monitor_curves.png)" in index
    with (tmp_path / "out" / "monitor_curves.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 2 * 2 * 2 * len(STEPS)  # tasks × methods × metrics × steps


def test_report_rows_plans_and_diagnostics(t1, tmp_path):
    """runs.csv has one row per finished job with its metrics and run ids; the plans of
    every finished job with artifacts are copied where the export promises; the
    diagnostics table averages the seeds."""
    from analysis.export import write_rows

    report = build_report(t1, tmp_path / "out", ["table1"], plans_dir=tmp_path / "plans")
    with (tmp_path / "out" / "runs.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 9                                   # the finished jobs of t1
    umaze = [r for r in rows if r["task"] == "maze2d_umaze" and r["method"] == "hgpmp"]
    assert [float(r["success_rate"]) for r in umaze] == [0.80, 0.84, 0.88]
    assert [r["seed"] for r in umaze] == ["0", "1", "2"]
    assert all(r["train_run_id"] and r["eval_run_id"] for r in rows)
    assert umaze[0]["waypoint_collision_rate"] == ""       # not logged by this job
    copied = tmp_path / "plans" / "maze2d_umaze" / "hgpmp" / "seed0.npz"
    assert copied.is_file() and copied in report.files
    with np.load(copied) as data:
        assert data["positions"].shape == (3, 16, 2)
    diag = report.tables["diagnostics"]
    row = diag.rows[diag.column("Method").index("Hierarchical GPMP")]
    assert row[diag.columns.index("Success")] == "0.84"
    assert write_rows(t1, tmp_path / "again.csv").read_text() == (
        tmp_path / "out" / "runs.csv").read_text()


def test_report_rejects_unknown_part(t1, tmp_path):
    with pytest.raises(ValueError, match="choose from"):
        build_report(t1, tmp_path, ["table9"])


def test_cli_logs_to_parent(store, tmp_path, capsys):
    out = tmp_path / "cli"
    main(["--sweep", "t1", "--tracking-uri", store.uri, "--scale", "cpu", "--out", str(out),
          "--what", "table1", "table2", "--log-to-parent"])
    printed = capsys.readouterr().out
    assert "9/12 jobs finished, 3 missing" in printed
    assert (out / "table1.md").is_file() and (out / "table2.tex").is_file()
    from hdiff.tracking import client

    logged = {a.path for a in client(store.uri).list_artifacts(store.parent_run_id, "report")}
    assert {"report/table1.md", "report/table1.tex", "report/missing.md",
            "report/report.md"} <= logged


def test_cli_errors_exit_with_message(store, tmp_path, capsys):
    for args, message in ((["--sweep", "abl", "--out", str(tmp_path), "--what", "table1",
                            "--log-to-parent"], "no sweep parent run"),
                          (["--sweep", "t1", "--scale", "paper"],
                           "no training or evaluation runs")):
        with pytest.raises(SystemExit) as stop:
            main([*args, "--tracking-uri", store.uri])
        err = capsys.readouterr().err.strip().splitlines()
        assert stop.value.code == 2 and len(err) == 1 and err[0].startswith("error: ")
        assert message in err[0]
    with pytest.raises(SystemExit) as stop:   # a look-up creates no store
        main(["--sweep", "t1", "--tracking-uri", f"sqlite:///{tmp_path / 'none.db'}"])
    assert stop.value.code == 2 and not (tmp_path / "none.db").exists()
    assert "no MLflow store at" in capsys.readouterr().err


def test_export_takes_the_newest_finished_job_of_a_cell(tmp_path, monkeypatch):
    """Two finished runs of one (task, method, seed) cell, e.g. a re-run at a new protocol:
    the exported plans are the newer run's, the one the tables use, whatever the order."""
    from types import SimpleNamespace

    import analysis.export as export
    from analysis.runs import Job, RunSet

    def run(run_id, start, status="FINISHED"):
        info = SimpleNamespace(run_id=run_id, start_time=start, status=status)
        return SimpleNamespace(info=info, data=SimpleNamespace(tags={}, params={}))

    files = {}
    for rid in ("old", "new", "newer_failed"):
        files[rid] = tmp_path / f"{rid}.npz"
        np.savez(files[rid], who=np.array(rid))
    monkeypatch.setattr(export, "download_artifact", lambda rid, *_a: files[rid])
    jobs = [Job("kuka_stack", "hgpmp", "0", "cpu", run("t2", 2), run("new", 2)),
            Job("kuka_stack", "hgpmp", "0", "cpu", run("t1", 1), run("old", 1)),
            Job("kuka_stack", "hgpmp", "0", "cpu", run("t3", 3), run("newer_failed", 3,
                                                                     "FAILED"))]
    for order in (jobs, jobs[::-1]):
        runs = RunSet("sqlite://", "test", order, ["kuka_stack"], ["hgpmp"], ["0"])
        assert runs.finished_cells()[("kuka_stack", "hgpmp", "0")].eval_run_id == "new"
        paths, notes = export.export_plans(runs, tmp_path / "plans", tmp_path / "cache")
        assert paths == [tmp_path / "plans" / "kuka_stack" / "hgpmp" / "seed0.npz"]
        assert str(np.load(paths[0])["who"]) == "new" and notes == []


def test_training_efficiency_points_thresholds_and_figure(t1, tmp_path):
    """The 100-task points of tests/analysis/conftest.py (CURVE): the CSV row per (task,
    method, metric, step), steps to threshold against the best final success, Diffuser's
    steps over hgpmp's, the plateau flags, and a figure."""
    from analysis.efficiency import write_efficiency
    from tests.analysis.conftest import CURVE_STEPS

    files, notes = write_efficiency(t1, tmp_path)
    assert not notes
    with (tmp_path / "training_efficiency.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert list(rows[0]) == ["task", "method", "metric", "step", "mean", "low", "high",
                             "seeds", "n_tasks"]
    maze = [r for r in rows if r["task"] == "maze2d_umaze"]
    assert len(maze) == 2 * 2 * len(CURVE_STEPS)      # methods × metrics × steps
    last = next(r for r in maze if r["method"] == "hgpmp" and r["metric"] == "success_rate"
                and r["step"] == "2000")
    assert float(last["mean"]) == pytest.approx(0.87) and last["seeds"] == "3"
    assert 0.0 <= float(last["low"]) < 0.87 < float(last["high"]) <= 1.0
    kuka = {(r["method"], r["metric"], r["step"]): r for r in rows if r["task"] == "kuka_stack"}
    # KUKA: executed success (the figure's), geometric success (CSV only) and AR
    assert {m for _, m, _ in kuka} == {"executed_success_rate", "success_rate", "roughness"}
    # 0.45 + 0.1 + 0.01 · seed over seeds 0, 1 and the still-training 2's logged point
    geo = kuka[("diffuser", "success_rate", "2000")]
    assert float(geo["mean"]) == pytest.approx(0.56) and geo["seeds"] == "3"
    table = (tmp_path / "steps_to_threshold.md").read_text()
    # best final 0.87: 0.5× = 0.435 (hgpmp at 250, Diffuser at 2000), 0.8× = 0.696 (hgpmp
    # at 500, Diffuser never within its 2000 steps)
    assert "- Maze2D U-Maze, success ≥ 0.5 × best final (0.435): 8.0×" in table
    assert "- Maze2D U-Maze, success ≥ 0.8 × best final (0.696): > 4× (Diffuser not within" \
        in table
    assert "| Maze2D U-Maze | Hierarchical GPMP | success ≥ 0.8 × best final (0.696) | 500 | " \
        "3/3 | yes |" in table
    assert "| Maze2D U-Maze | Diffuser | success ≥ 0.8 × best final (0.696) | not reached | " \
        "0/3 | **no** (still changing) |" in table
    assert (tmp_path / "training_efficiency.png").stat().st_size > 10_000
    assert any(p.name == "training_efficiency.pdf" for p in files)


def test_training_efficiency_intervals_stay_in_their_metrics_range():
    """Two seeds far apart give a Student-t interval wider than the values (t = 12.7):
    success is clipped to [0, 1], AR (a mean of step lengths) below at 0 only."""
    from analysis.efficiency import AR, Points

    ar = Points("maze2d_umaze", "diffuser", AR, {250: [0.05, 0.30]}, n_tasks=100)
    mean, low, high = ar.interval(250)
    assert mean == pytest.approx(0.175) and low == 0.0 and high > 0.30
    sr = Points("maze2d_umaze", "diffuser", "success_rate", {250: [0.1, 0.9]}, n_tasks=100)
    assert sr.interval(250) == (pytest.approx(0.5), 0.0, 1.0)
