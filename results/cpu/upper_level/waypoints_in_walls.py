"""Re-score the saved plans of Maze2D evaluation runs with the current metrics and print
success, waypoint_collision_rate and velocity MAE per run (results/cpu/README.md).

    python results/cpu/upper_level/waypoints_in_walls.py <experiment> [tag=value ...]
"""
import sys
from pathlib import Path

import numpy as np
from mlflow import MlflowClient

from hdiff.tasks.maze2d.metrics import score

experiment, *filters = sys.argv[1:]
mlc = MlflowClient("sqlite:///mlflow.db")
exp = mlc.get_experiment_by_name(experiment)
flt = " and ".join(["tags.`hdiff.role` = 'eval'", "tags.`hdiff.task` = 'maze2d_umaze'"]
                   + [f"tags.`hdiff.{k}` = '{v}'" for k, v in (f.split("=") for f in filters)])
rows = []
for run in mlc.search_runs([exp.experiment_id], filter_string=flt):
    plans = dict(np.load(Path("runs") / run.info.run_id / "plans.npz"))
    if "waypoints" not in plans:
        continue
    m = score(plans)
    t = run.data.tags
    rows.append((t["hdiff.method"], t["hdiff.seed"], t.get("hdiff.upper_run", "")[:8],
                 m["success_rate"], m["waypoint_collision_rate"], m["velocity_mae"]))
print("method            seed upper    success waypoints_in_walls velocity_mae")
for r in sorted(rows):
    print(f"{r[0]:<17} {r[1]:<4} {r[2]:<8} {r[3]:7.2f} {r[4]:18.2f} {r[5]:12.3f}")
