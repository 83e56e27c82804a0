"""KUKA: does a plan miss because of its flag timing or because of its motion?

From each final evaluation's ``plans.npz`` (tool path ``ee`` (B, H, 3), targets g and p,
and the scorer's per-plan ``grasp_ok``, ``place_ok`` and ``grasp_dist`` at the scored flag
times), with d_g(t) = ‖ee_t − g‖ and d_p(t) = ‖ee_t − p‖:

- *grasp at flag* / *place at flag*: the two halves of the geometric criterion;
- *grasp reached*: min_t d_g(t) < grasp_tol, at any step;
- *place reached*: min_t d_p(t) < place_tol;
- *best-timed flags*: some t1 < t2 with d_g(t1) < grasp_tol and d_p(t2) < place_tol, the
  geometric success the same motion would score with its flags at its best steps.

Geometric success ≤ best-timed flags: the gap is what the flag timing costs, and what
best-timed flags still miss is the motion.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from analysis.paper import method_label, task_label
from analysis.runs import RunSet
from analysis.tables import Table

STATS = ("geometric", "grasp_at_flag", "grasp_reached", "place_at_flag", "place_reached",
         "best_timed", "grasp_miss_cm", "closest_grasp_cm")
COLUMNS = ["Task", "Method", "Seeds", "Geometric", "Grasp at flag", "Grasp reached",
           "Place at flag", "Place reached", "Best-timed flags", "Per seed (geometric / "
           "best-timed, %)", "Median grasp miss at flag", "Median closest approach"]


def reach_stats(plans: Mapping[str, np.ndarray]) -> dict[str, float]:
    """Shares (0–1) and median distances (cm) of one evaluation's plans (module doc)."""
    ee = np.asarray(plans["ee"], float)
    d_g = np.linalg.norm(ee - np.asarray(plans["grasp_point"], float)[:, None], axis=-1)
    d_p = np.linalg.norm(ee - np.asarray(plans["place_point"], float)[:, None], axis=-1)
    hit_g, hit_p = d_g < float(plans["grasp_tol"]), d_p < float(plans["place_tol"])
    first_g = np.where(hit_g.any(1), hit_g.argmax(1), ee.shape[1])
    best = (hit_p & (np.arange(ee.shape[1])[None] > first_g[:, None])).any(1)
    return {"geometric": float(np.mean(plans["success"])),
            "grasp_at_flag": float(np.mean(plans["grasp_ok"])),
            "grasp_reached": float(hit_g.any(1).mean()),
            "place_at_flag": float(np.mean(plans["place_ok"])),
            "place_reached": float(hit_p.any(1).mean()),
            "best_timed": float(best.mean()),
            "grasp_miss_cm": float(np.median(plans["grasp_dist"]) * 100),
            "closest_grasp_cm": float(np.median(d_g.min(1)) * 100)}


def reach_table(runs: RunSet, plans: Mapping[str, Mapping[str, np.ndarray]]) -> Table:
    """One row per KUKA task × method: the means over the finished seeds whose plans are in
    ``plans`` (keyed by evaluation run id)."""
    rows, records = [], []
    for task, method, jobs in runs.cells_with_plans("kuka", plans):
        per = [reach_stats(plans[j.eval_run_id]) for j in jobs]
        mean = {k: float(np.mean([p[k] for p in per])) for k in STATS}
        seeds = ", ".join(f"s{j.seed}: {100 * p['geometric']:.0f} / "
                          f"{100 * p['best_timed']:.0f}" for j, p in zip(jobs, per,
                                                                         strict=True))
        rows.append([task_label(task), method_label(method), str(len(jobs)),
                     *(f"{100 * mean[k]:.1f} %" for k in STATS[:6]), seeds,
                     f"{mean['grasp_miss_cm']:.1f} cm", f"{mean['closest_grasp_cm']:.1f} cm"])
        records.append({"task": task, "method": method, "per_seed": per, **mean})
    notes = ["Grasp/place at flag: the tool within tolerance of the grasp/place point at the "
             "scored flag's rise/fall; reached: at any step; best-timed flags: grasp point "
             "then place point reached in that order, i.e. geometric success with the flags "
             "moved to the plan's best steps. Geometric ≤ best-timed: the gap is the flag "
             "timing's cost, the rest the motion's. Medians are means over seeds."]
    return Table("kuka_reach", f"KUKA stacking: flag timing or motion ({runs.source})",
                 COLUMNS, rows, notes, records)
