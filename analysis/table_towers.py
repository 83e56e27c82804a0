"""KUKA towers table: Diffuser's partial credit, full towers and where each tower failed.

One row per tower task (conditional, unconditional stacking, rearrangement) × method of
``task=kuka_tower`` runs, from the evaluation's ``eval/<kind>_*`` metrics
(:mod:`hdiff.tasks.kuka_tower.scoring`): partial credit (each stage's pair counted once
when made, out of 3; mean ± Student-t 95% across seeds, no interval for one seed),
full-tower rate (every pair standing at the end; t across seeds, Wilson for one seed),
and the share of episodes whose first failure is at stage 1, 2 or 3 and of each cause
(grasp missed, place missed, tower knocked over).  The ``data`` method is the oracle:
the demo script replanned from the executed state at every stage.
"""

from __future__ import annotations

from analysis.paper import method_label
from analysis.runs import RunSet, seed_key
from analysis.stats import mean_estimate, success_estimate
from analysis.tables import MISSING, Table, format_estimate
from hdiff.tasks.kuka_tower.goals import KINDS

TOWER_TASK = "kuka_tower"
COLUMNS = ["Tower task", "Method", "Partial credit", "Full tower", "Per seed (credit)",
           "First failure at stage 1 / 2 / 3", "Cause: grasp / place / knocked",
           "Seeds done"]


def has_towers(runs: RunSet) -> bool:
    return any(t == TOWER_TASK for (t, _, _) in runs.finished_cells())


def _share(jobs, kind: str, names: list[str]) -> str:
    if not jobs:
        return MISSING
    means = [sum(j.metrics.get(f"eval/{kind}_{n}", float("nan")) for j in jobs) / len(jobs)
             for n in names]
    return " / ".join(f"{m:.2f}" for m in means)


def towers_table(runs: RunSet) -> Table:
    cells = runs.finished_cells()
    rows, records = [], []
    for kind in KINDS:
        key = f"eval/{kind}_partial_credit"
        for method in runs.methods:
            jobs = sorted((j for (t, m, _), j in cells.items()
                           if t == TOWER_TASK and m == method and key in j.metrics),
                          key=lambda j: seed_key(j.seed))
            credit = [j.metrics[key] for j in jobs]
            full = [j.metrics[f"eval/{kind}_full_tower_rate"] for j in jobs]
            est_c = mean_estimate(credit) if credit else None
            est_f = success_estimate(full, jobs[0].trials) if full else None
            label = "Oracle (demo script)" if method == "data" else method_label(method)
            per_seed = ", ".join(f"s{j.seed}: {c:.2f}" for j, c in
                                 zip(jobs, credit, strict=True)) or MISSING
            rows.append([kind, label, format_estimate(est_c, 2), format_estimate(est_f, 2),
                         per_seed,
                         _share(jobs, kind, [f"first_failure_stage{k}" for k in (1, 2, 3)]),
                         _share(jobs, kind, ["first_failure_grasp", "first_failure_place",
                                             "first_failure_knocked"]),
                         f"{len(jobs)}/{len(runs.seeds)}"])
            records.append({"kind": kind, "method": method, "partial_credit": est_c,
                            "full_tower_rate": est_f})
    notes = ["Each stage is planned from the joints and block poses pybullet reports after "
             "the previous stage's execution; a block attaches only within the grasp "
             "tolerance of its grasp point (docs/kuka_tower.md).",
             "Partial credit: each stage's pair counts once, when it holds right after its "
             "stage (Diffuser's scoring), out of 3; full tower: all 3 pairs stand at the end.",
             "First failure: the first stage whose pair was not made or that toppled a pair "
             "standing before it; shares of episodes (the rest built the tower)."]
    return Table("towers", f"KUKA towers: partial credit and first failures ({runs.source})",
                 COLUMNS, rows, notes, records)
