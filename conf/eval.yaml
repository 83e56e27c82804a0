# hdiff-eval run=<MLflow run id | path/to/planner.pt> [n_tasks=100] [upper_run=<id | .pt>]
defaults:
  - experiment: cpu
  - planner: ancestral      # conf/planner: planner.sample_steps=8 for few-step DDIM
  - hydra: quiet
  - _self_

run: ???
n_tasks: 100
seed: 0
closed_loop: true
task_seed: null             # null: the task's fixed test tasks (eval.seed); another seed: validation
                            # tasks from a held-out stream of that seed, to choose settings on
upper_run: null             # KeyCond/hgpmp: evaluate with this upper level instead
expect_task: null           # e.g. maze2d_umaze: refuse a checkpoint of another task
tracking_uri: null
data_dir: data              # accepted like hdiff-train's (evaluation tasks need no dataset)
mlflow_experiment: hdiff
runs_dir: runs
device: auto
threads: null               # torch CPU threads; null: cores // (live hdiff jobs), as hdiff-train's
