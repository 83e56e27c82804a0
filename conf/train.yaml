# hdiff-train task=<conf/task> method=<conf/method> experiment=<smoke|cpu|paper> seed=0
defaults:
  - task: maze2d_umaze
  - method: hgpmp
  - experiment: cpu
  - optional method_task: ${method}_${task}   # conf/method_task: a method's per-task settings
  - optional experiment_task: ${experiment}_${task}   # conf/experiment_task: a scale's per-task settings
  - ablation: none          # conf/ablation/*: one-factor variations of hgpmp
  - planner: ancestral      # conf/planner: planner.sample_steps=8 for few-step DDIM
  - hydra: quiet
  - _self_

seed: 0
data_dir: data
tracking_uri: null          # null: $MLFLOW_TRACKING_URI, else sqlite:///mlflow.db
mlflow_experiment: hdiff
runs_dir: runs              # checkpoints and model files: <runs_dir>/<run id>/
upper_run: null             # reuse an upper level: its run id or planner.pt path
reuse_weights: true         # EDMP evaluates a finished identical Diffuser network instead of training one (hdiff/pipeline/reuse.py)
resume: false               # continue the newest unfinished run of this config
extend_upper: false         # a new upper level continues the finished one of this config at fewer steps (hdiff/pipeline/extend.py)
sweep: null                 # set by sweeps/*.yaml: tags runs and links them to a parent run
progress_bar: auto          # auto: a RichProgressBar only on a terminal, else plain lines
progress_every_s: 20        # seconds between two plain progress lines (no terminal)
device: auto                # Lightning accelerator: auto | cpu | gpu
devices: 1                  # >1: multi-GPU DDP (on SLURM set tasks_per_node to match)
strategy: auto              # Lightning strategy, e.g. ddp
threads: null               # torch CPU threads; null: cores // (live hdiff jobs), re-checked while training
