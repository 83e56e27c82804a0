"""Table I, Table II, ablations and the missing jobs from the synthetic store (conftest)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from analysis.ablations import ablation_factors, ablation_table
from analysis.missing import missing_table
from analysis.runs import load_runs
from analysis.table_closed_loop import closed_loop_table, has_closed_loop
from analysis.table_executed import executed_table, has_executed
from analysis.table_kuka_reach import reach_stats, reach_table
from analysis.table_maze_failures import (
    against_own_prior,
    against_reference,
    failures_table,
    outcomes,
)
from analysis.table_success import success_table
from analysis.table_velocity import per_plan_velocity_mae, velocity_table
from analysis.tables import MISSING, latex_escape
from tests.analysis.conftest import kuka_plans, maze_plans

T975 = {1: 12.706204736174698, 2: 4.302652729911275}


def row(table, task, method):
    hits = [r for r in table.rows if r[0] == task and r[1] == method]
    assert len(hits) == 1, table.rows
    return dict(zip(table.columns, hits[0], strict=True))


@pytest.fixture(scope="module")
def t1(store):
    return load_runs(store.uri, sweep="t1")


def test_sweep_membership_includes_reused_runs(t1, store):
    assert t1.tasks == ["maze2d_umaze", "kuka_stack"]
    assert t1.methods == ["diffuser", "hgpmp"]
    assert t1.seeds == ["0", "1", "2"]
    assert t1.parent_run_id == store.parent_run_id
    kuka = t1.cells()[("kuka_stack", "diffuser", "0")]
    assert kuka.finished and kuka.train_run.data.tags["hdiff.sweep"] == "old"


def test_table1_numbers_and_intervals(t1):
    table = success_table(t1)
    maze = row(table, "Maze2D U-Maze", "Diffuser")
    assert maze["Success (k/n)"] == "46/100"
    assert maze["Mean ± 95% CI"] == f"0.460 ± {T975[2] * 0.06 / math.sqrt(3):.3f}" == \
        "0.460 ± 0.149"
    assert maze["Per seed (k)"] == "s0: 40, s1: 46, s2: 52"
    assert (maze["Interval"], maze["Seeds done"], maze["Paper"]) == ("t, 3 seeds", "3/3",
                                                                     "48/100")
    ours = row(table, "Maze2D U-Maze", "Hierarchical GPMP")
    assert (ours["Success (k/n)"], ours["Mean ± 95% CI"], ours["Paper"]) == (
        "84/100", "0.840 ± 0.099", "81/100")
    kd = row(table, "KUKA stacking", "Diffuser")
    assert (kd["Success (k/n)"], kd["Mean ± 95% CI"], kd["Seeds done"], kd["Paper"]) == (
        "32/100", f"0.320 ± {T975[1] * 0.04 / math.sqrt(2) / math.sqrt(2):.3f}", "2/3", "31/100")
    kh = row(table, "KUKA stacking", "Hierarchical GPMP")
    assert kh["Mean ± 95% CI"] == "0.700 [0.604, 0.781]"
    assert (kh["Interval"], kh["Success (k/n)"], kh["Paper"]) == (
        "Wilson, 1 run of 100", "70/100", "70/100")
    assert len(table.rows) == 4
    assert table.column("Paper") == ["48/100", "81/100", "31/100", "70/100"]
    assert any("not split by maze" in n for n in table.notes)
    rec = next(r for r in table.records if r["task"] == "kuka_stack" and r["method"] == "hgpmp")
    assert rec["k"] == [70] and round(rec["estimate"].low, 4) == 0.6042


def test_table2_numbers(t1):
    table = velocity_table(t1)
    assert [r[0] for r in table.rows] == ["Maze2D U-Maze"] * 2  # KUKA has no velocity MAE
    d, h = row(table, "Maze2D U-Maze", "Diffuser"), row(table, "Maze2D U-Maze",
                                                          "Hierarchical GPMP")
    col = "Velocity MAE (mean ± 95% CI)"
    assert d[col] == f"0.2200 ± {T975[2] * 0.02 / math.sqrt(3):.4f}" == "0.2200 ± 0.0497"
    assert h[col] == "0.0800 ± 0.0248"
    assert (d["Paper"], h["Paper"]) == ("0.2187", "0.0767")
    assert d["Per seed"] == "s0: 0.2000, s1: 0.2200, s2: 0.2400"


def test_table2_one_seed_interval_over_plans(store):
    runs = load_runs(store.uri, sweep="t1", seeds=[0])
    job = runs.cells()[("maze2d_umaze", "diffuser", "0")]
    per_plan = {job.eval_run_id: per_plan_velocity_mae(maze_plans(0.2))}
    d = row(velocity_table(runs, per_plan), "Maze2D U-Maze", "Diffuser")
    assert d["Interval"] == "t over 3 plans, 1 run"
    assert d["Velocity MAE (mean ± 95% CI)"] == \
        f"0.2000 ± {T975[2] * 0.1 / math.sqrt(3):.4f}" == "0.2000 ± 0.2484"
    assert d["Seeds done"] == "1/1"


def test_per_plan_velocity_mae_known_offsets():
    assert per_plan_velocity_mae(maze_plans(0.2)) == pytest.approx([0.1, 0.2, 0.3], abs=1e-4)
    with pytest.raises(ValueError, match="Maze2D plans.npz"):
        per_plan_velocity_mae({"positions": 0})


def test_missing_jobs_listed(t1):
    table = missing_table(t1)
    got = {(r["task"], r["method"], r["seed"]): r["status"] for r in table.records}
    assert got == {("kuka_stack", "diffuser", "2"): "training (RUNNING)",
                   ("kuka_stack", "hgpmp", "1"): "evaluation FAILED",
                   ("kuka_stack", "hgpmp", "2"): "not started"}
    assert "3 of 12 jobs" in table.notes[0]
    assert table.rows[-1][4] == MISSING


def test_explicit_grid_adds_missing_cells(store):
    runs = load_runs(store.uri, sweep="t1", methods=["diffuser", "edmp", "hgpmp"])
    table = success_table(runs)
    edmp = row(table, "KUKA stacking", "EDMP")
    assert (edmp["Mean ± 95% CI"], edmp["Seeds done"], edmp["Paper"]) == (MISSING, "0/3",
                                                                          "34/100")
    assert len(missing_table(runs).rows) == 3 + 6


def test_ablation_factors_and_groups(store):
    runs = load_runs(store.uri, sweep="abl")
    assert ablation_factors(runs.jobs) == ["config.method.ky_scale"]
    table = ablation_table(runs)
    assert table.columns[:3] == ["Task", "Method", "ky_scale"]
    assert [r[2] for r in table.rows] == ["0.5", "2.0"]
    half = T975[1] * math.sqrt(0.005) / math.sqrt(2)
    assert [r[3] for r in table.rows] == [f"0.650 ± {half:.3f}", f"0.250 ± {half:.3f}"]
    vel = {r["factors"]["config.method.ky_scale"]: r["velocity_mae"].mean
           for r in table.records}
    assert vel == pytest.approx({"0.5": 0.55, "2.0": 2.05})
    assert [r[-1] for r in table.rows] == ["2/2", "2/2"]
    assert any("1 evaluation run(s) without a training run" in n for n in table.notes)
    notes = runs.duplicate_notes()
    assert len(notes) == 2 and notes[0].startswith("maze2d_umaze/hgpmp/seed 0: 2 runs")
    assert load_runs(store.uri, sweep="t1").duplicate_notes() == []


def test_standalone_evaluation_is_a_job(store):
    runs = load_runs(store.uri, sweep="abl")
    solo = runs.cells()[("maze2d_umaze", "diffuser", "0")]
    assert solo.train_run is None and solo.finished and solo.params == {}
    d = row(success_table(runs), "Maze2D U-Maze", "Diffuser")
    assert (d["Success (k/n)"], d["Interval"]) == ("50/100", "Wilson, 1 run of 100")


def test_unknown_sweep_and_experiment_raise(store):
    with pytest.raises(ValueError, match="no training or evaluation runs"):
        load_runs(store.uri, sweep="nope")
    with pytest.raises(ValueError, match="no MLflow experiment"):
        load_runs(store.uri, experiment="nope")
    with pytest.raises(ValueError, match="--sweep NAME"):
        load_runs(store.uri)


def test_markdown_and_latex(t1, tmp_path):
    table = success_table(t1)
    md, tex = table.write(tmp_path)
    text = md.read_text()
    assert "| Maze2D U-Maze | Diffuser | 46/100 | 0.460 ± 0.149 |" in text
    latex = tex.read_text()
    assert r"0.460 $\pm$ 0.149" in latex and r"\label{tab:table1}" in latex
    assert r"KUKA stacking & Diffuser & 32/100" in latex
    assert latex_escape("a_b 5% —") == r"a\_b 5\% ---"


def test_closed_loop_table(t1, store):
    assert has_closed_loop(t1) and not has_closed_loop(load_runs(store.uri, sweep="abl"))
    table = closed_loop_table(t1)
    d = row(table, "Maze2D U-Maze", "Diffuser")
    assert d["Closed-loop success (mean ± 95% CI)"] == "0.360 ± 0.149"
    assert d["D4RL score (mean ± 95% CI)"] == f"46.0 ± {T975[2] * 6 / math.sqrt(3):.1f}"
    assert [r[0] for r in table.rows] == ["Maze2D U-Maze"] * 2


def test_executed_table_has_both_success_columns(t1, store):
    assert has_executed(t1) and not has_executed(load_runs(store.uri, sweep="abl"))
    table = executed_table(t1)
    assert [r[0] for r in table.rows] == ["KUKA stacking"] * 2
    d = row(table, "KUKA stacking", "Diffuser")   # seeds 0 (0.30) and 1 (0.34)
    half = T975[1] * 0.02 * math.sqrt(2) / math.sqrt(2)
    assert d["Geometric success (paper)"] == f"0.320 ± {half:.3f}"
    assert d["Executed success"] == f"0.160 ± {half / 2:.3f}"
    assert d["Geometric, raw flags"] == f"0.270 ± {half:.3f}"
    assert d["Per seed (geometric / executed, k)"] == "s0: 30 / 15, s1: 34 / 17"
    h = row(table, "KUKA stacking", "Hierarchical GPMP")   # one finished seed: Wilson
    assert h["Executed success"].startswith("0.350 [") and h["Seeds done"] == "1/3"


def test_reach_separates_flag_timing_from_motion():
    plans = kuka_plans()   # plan 0 meets g and p at its flags; plan 1 passes both elsewhere
    st = reach_stats(plans)
    assert (st["geometric"], st["grasp_at_flag"], st["place_at_flag"]) == (0.5, 0.5, 0.5)
    assert (st["grasp_reached"], st["place_reached"], st["best_timed"]) == (1.0, 1.0, 1.0)
    assert st["closest_grasp_cm"] == pytest.approx(0.0, abs=1e-5)
    d0, d1 = 0.0, 100 * math.dist(plans["ee"][1, 3], plans["grasp_point"][1])
    assert st["grasp_miss_cm"] == pytest.approx((d0 + d1) / 2, rel=1e-5)
    late = dict(plans, ee=plans["ee"][:, ::-1].copy())   # p before g: no order works
    st = reach_stats(late)
    assert st["grasp_reached"] == st["place_reached"] == 1.0 and st["best_timed"] == 0.0
    near = dict(plans, ee=plans["ee"] + [0.0, 0.0, 0.024])   # inside the 2.5 cm tolerance
    assert reach_stats(near)["best_timed"] == 1.0
    far = dict(plans, ee=plans["ee"] + [0.0, 0.0, 0.026])
    assert reach_stats(far)["grasp_reached"] == reach_stats(far)["best_timed"] == 0.0


def test_reach_table_from_the_plans_of_each_seed(t1, tmp_path):
    from analysis.report import Report, _family_plans

    report = Report(tmp_path)
    table = reach_table(t1, _family_plans(t1, tmp_path, report, "kuka", "KUKA reach table"))
    d = row(table, "KUKA stacking", "Diffuser")   # seed 1 logged no plans: seed 0 only
    assert d["Seeds"] == "1" and d["Geometric"] == "50.0 %"
    assert d["Grasp reached"] == "100.0 %" and d["Best-timed flags"] == "100.0 %"
    assert d["Per seed (geometric / best-timed, %)"] == "s0: 50 / 100"
    assert any("no plans for kuka_stack/diffuser/s1" in n for n in report.notes)
    assert {r[0] for r in table.rows} == {"KUKA stacking"}


def umaze_top_row_plans(y_offsets, goal_shift=0.0, waypoints=None) -> dict:
    """Straight plans along umaze's free top row (y = 1, the wall face for the ball's
    centre at y = 1.4), each lifted by its offset, to the goal at (1, 1) shifted in x."""
    x = np.linspace(-1.0, 1.0, 32)
    pos = np.stack([np.c_[x, np.full_like(x, 1.0 + dy)] for dy in y_offsets])
    n = len(y_offsets)
    plans = {"positions": pos.astype(np.float32), "velocities": np.zeros_like(pos, np.float32),
             "starts": np.c_[pos[:, 0], np.zeros((n, 2))].astype(np.float32),
             "goals": np.tile([1.0 + goal_shift, 1.0], (n, 1)).astype(np.float32),
             "maze": np.array("umaze"), "dt": np.array(0.01)}
    if waypoints is not None:
        plans["waypoints"] = waypoints
    return plans


def test_maze_outcomes_split_every_plan_once():
    """Free, 0.02 into the top wall (a graze), 0.05 into it (a collision); shifting the goal
    0.6 away makes every plan a goal miss whatever the walls."""
    out = outcomes(umaze_top_row_plans([0.0, 0.42, 0.45]))
    assert [out[k].tolist() for k in ("success", "graze", "collision", "goal_missed")] == [
        [True, False, False], [False, True, False], [False, False, True], [False] * 3]
    np.testing.assert_allclose(out["depth"], [0.0, 0.02, 0.05], atol=1e-6)
    far = outcomes(umaze_top_row_plans([0.0, 0.42, 0.6], goal_shift=0.6))
    assert far["goal_missed"].all() and not (far["success"] | far["graze"]).any()


def test_against_reference_pairs_plans_with_the_same_keys_only():
    keys = np.zeros((3, 2, 4), np.float32)
    mine = umaze_top_row_plans([0.0, 0.0, 0.6], waypoints=keys)     # ok, ok, fails
    ref = umaze_top_row_plans([0.6, 0.0, 0.0], waypoints=keys)       # fails, ok, ok
    assert against_reference(mine, ref) == (1, 1)
    assert against_reference(mine, umaze_top_row_plans([0.6] * 3, waypoints=keys)) == (2, 0)
    assert against_reference(mine, umaze_top_row_plans([0.0] * 3, waypoints=keys + 1)) is None
    assert against_reference(umaze_top_row_plans([0.0] * 3), ref) is None


def test_against_own_prior_scores_xi_as_a_plan_beside_each_plan():
    mine = umaze_top_row_plans([0.0, 0.0, 0.6])                    # ok, ok, fails
    xi = umaze_top_row_plans([0.6, 0.0, 0.0])["positions"]          # fails, ok, ok
    assert against_own_prior({**mine, "prior_positions": xi}) == (1, 1)
    assert against_own_prior({**mine, "prior_positions": mine["positions"]}) == (0, 0)
    assert against_own_prior(mine) is None                           # no ξ in the plans


def test_ablation_rows_count_their_plans_against_their_own_prior(store):
    """Given each job's plans, every ablation row sums won / lost against ξ over its seeds:
    ky_scale 0.5 plans (ok, ok, fail) against ξ (fail, ok, ok), ky_scale 2.0 plans that all
    fail; a row whose plans hold no ξ gets no count."""
    runs = load_runs(store.uri, sweep="abl")
    xi = umaze_top_row_plans([0.6, 0.0, 0.0])["positions"]
    plans = {}
    for job in runs.jobs:
        if job.train_run is not None and job.finished:
            good = job.params["config.method.ky_scale"] == "0.5"
            plans[job.eval_run_id] = {
                **umaze_top_row_plans([0.0, 0.0, 0.6] if good else [0.6] * 3),
                "prior_positions": xi}
    table = ablation_table(runs, plans=plans)
    col = table.columns.index("Against own ξ: won / lost")
    assert [r[col] for r in table.rows] == ["2 / 2 (2 seeds)", "0 / 4 (2 seeds)"]
    assert [r["against_prior"] for r in table.records] == [[2, 2], [0, 4]]
    assert any(n.startswith("Against own ξ") for n in table.notes)
    no_prior = {k: {n: v for n, v in p.items() if n != "prior_positions"}
                for k, p in plans.items()}
    assert [r[col] for r in ablation_table(runs, plans=no_prior).rows] == [MISSING] * 2
    assert "Against own ξ: won / lost" not in ablation_table(runs).columns


def test_failures_table_from_the_plans_of_each_seed(t1, tmp_path):
    from analysis.report import Report, _family_plans

    report = Report(tmp_path)
    table = failures_table(t1, _family_plans(t1, tmp_path, report, "maze2d", "failures"))
    assert {r[0] for r in table.rows} == {"Maze2D U-Maze"}
    d = row(table, "Maze2D U-Maze", "Diffuser")
    shares = [float(d[c].rstrip(" %")) for c in table.columns[3:7]]
    assert sum(shares) == pytest.approx(100.0, abs=0.2)
    assert d["Against ξ, same keys: won / lost"] == MISSING      # no gp_mean in the store
