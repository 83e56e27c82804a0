# SLURM through submitit: hdiff-train --config-dir sweeps --config-name table1 \
#   experiment=paper hydra/launcher=hdiff_slurm hydra.launcher.partition=<yours>
# For multi-GPU DDP inside a job: devices=N strategy=ddp hydra.launcher.tasks_per_node=N
defaults:
  - submitit_slurm

timeout_min: 720
nodes: 1
tasks_per_node: 1
gpus_per_node: ${devices}
cpus_per_task: 8
mem_gb: 32
partition: null
array_parallelism: 64
setup: []
