"""Train (or reuse) a Maze2D umaze upper level for STEPS steps and print the share of its
sampled waypoint sets that put the ball inside a wall (3 sampling seeds, the 100 eval tasks),
beside the share in 2000 training windows.

    python results/cpu/upper_level/train_upper.py STEPS MLFLOW_EXPERIMENT SEED
"""
import sys
from pathlib import Path

import numpy as np
import torch
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from hdiff.pipeline.train import ensure_upper, load_dataset
from hdiff.planners.stats import dataset_stats
from hdiff.tasks import get_task
from hdiff.tasks.maze2d.geometry import penetration
from hdiff.tasks.maze2d.layouts import Maze

steps, exp_name, seed = int(sys.argv[1]), sys.argv[2], int(sys.argv[3])
torch.set_num_threads(1)
with initialize_config_dir(str(Path("conf").resolve()), version_base=None):
    cfg = compose("train", overrides=["task=maze2d_umaze", "method=hgpmp", "experiment=cpu",
                                      f"experiment.upper.steps={steps}",
                                      f"mlflow_experiment={exp_name}", "progress_bar=false",
                                      f"seed={seed}"])
task = get_task(cfg.task)
dataset = load_dataset(task, cfg)
stats = dataset_stats(task, dataset, OmegaConf.to_container(cfg.method, resolve=True),
                      seed=seed)
ref, upper = ensure_upper(cfg, task, dataset, stats)
maze = Maze("umaze")
cond = task.eval_conditions(100, int(task.cfg.eval.seed))
rates = []
for s in range(3):
    up = upper.sample(cond["upper_cond"], torch.Generator().manual_seed(s))
    rates.append(np.mean([penetration(maze, w[:, :2]).max() > 0 for w in up]))
idx = np.random.default_rng(0).choice(len(dataset), 2000, replace=False)
data = np.mean([penetration(maze, np.asarray(dataset[i]["upper_target"])[:, :2]).max() > 0
                for i in idx])
print(f"upper steps {steps} run {ref['run_id']}: plans with a waypoint in a wall "
      f"{np.mean(rates):.3f} (3 sampling seeds: {rates}); training windows {data:.3f}")
