"""The evidence behind the tables: one row per job, and the plans that produced them.

* ``runs.csv``: one row per finished (task, method, seed[, ablation]) job with the final
  evaluation's headline metrics, both run ids and the evaluation's kind (``final``;
  ``untagged`` for runs made before the kinds were tagged) and sampler settings
  (``full chain``, ``sample_steps=8``, ...), so a table can be rebuilt or checked without
  MLflow.
* ``--plans-dir DIR``: each job's ``plans.npz`` copied to
  ``DIR/<task>/<method>[-<ablation>]/seed<k>.npz``, so anyone can re-score the plans
  (``Maze2DTask.score`` / ``hdiff.tasks.maze2d.score``).
"""

from __future__ import annotations

import csv
import shutil
from pathlib import Path

from analysis.runs import RunSet, eval_settings, newest_by, seed_key
from hdiff.tracking import TAG, download_artifact

#: CSV column → final-evaluation metric
COLUMNS = {
    "success_rate": "eval/success_rate",
    "velocity_mae": "eval/velocity_mae",
    "roughness": "eval/roughness",
    "dataset_roughness": "eval/dataset_roughness",
    "closed_loop_success_rate": "eval/closed_loop_success_rate",
    "executed_success_rate": "eval/executed_success_rate",
    "executed_grasp_rate": "eval/executed_grasp_rate",
    "success_rate_raw": "eval/success_rate_raw",
    "key_fallback_rate": "eval/key_fallback_rate",
    "waypoint_collision_rate": "eval/waypoint_collision_rate",
    "success_rate_wp_in_wall": "eval/success_rate_wp_in_wall",
    "success_rate_wp_free": "eval/success_rate_wp_free",
    "plan_prior_rms": "eval/plan_prior_rms",
    "start_error": "eval/start_error",
    "final_distance": "eval/final_distance",
    "partial_credit": "eval/partial_credit",
    "full_tower_rate": "eval/full_tower_rate",
}


def _ablation(job) -> str:
    run = job.train_run or job.eval_run
    return run.data.tags.get(f"{TAG}ablation", "none") if run is not None else "none"


def _jobs(runs: RunSet):
    return sorted((j for j in runs.jobs if j.finished and runs.in_grid(j)),
                  key=lambda j: (runs.tasks.index(j.task), runs.methods.index(j.method),
                                 _ablation(j), seed_key(j.seed)))


def write_rows(runs: RunSet, path: Path) -> Path:
    """``runs.csv`` (see the module docstring); empty cells for metrics a job lacks."""
    path = Path(path)
    with path.open("w", newline="") as f:
        out = csv.writer(f)
        out.writerow(["task", "method", "ablation", "seed", *COLUMNS, "train_run_id",
                      "eval_run_id", "eval_kind", "eval_settings"])
        for job in _jobs(runs):
            m = job.metrics
            out.writerow([job.task, job.method, _ablation(job), job.seed,
                          *(f"{m[k]:.6g}" if k in m else "" for k in COLUMNS.values()),
                          job.train_run.info.run_id if job.train_run else "",
                          job.eval_run_id, job.eval_kind, eval_settings(job.eval_run)])
    return path


def export_plans(runs: RunSet, plans_dir: Path, cache: Path
                 ) -> tuple[list[Path], list[str]]:
    """Copy every finished job's ``plans.npz`` under ``plans_dir`` (module docstring);
    where several finished jobs share a file name, the newest one's (the one the tables
    use). Returns the copies and a note per job whose evaluation has no plans."""
    paths, notes = [], []
    jobs = newest_by(_jobs(runs), lambda j: (j.task, j.method, _ablation(j), j.seed))
    for job in jobs.values():
        try:
            src = download_artifact(job.eval_run_id, "plans.npz",
                                    Path(cache) / job.eval_run_id, runs.tracking_uri)
        except FileNotFoundError as err:
            notes.append(f"plans of {job.task}/{job.method}/seed {job.seed} not exported: "
                         f"{err}")
            continue
        ablation = _ablation(job)
        name = job.method if ablation == "none" else f"{job.method}-{ablation}"
        dst = Path(plans_dir) / job.task / name / f"seed{job.seed}.npz"
        dst.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(src, dst)
        paths.append(dst)
    return paths, notes
