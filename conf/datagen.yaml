# hdiff-datagen: build a task's dataset.  Example:
#   hdiff-datagen task=maze2d_umaze n_steps=1000000 seed=0 data_dir=data
defaults:
  - task: maze2d_umaze
  - hydra: quiet
  - _self_

seed: 0
data_dir: data
tracking_uri: null   # accepted like hdiff-train's and hdiff-eval's; datagen logs no run
runs_dir: runs       # accepted likewise; datagen writes no model
# task-specific size overrides; null keeps the task config's default
n_steps: null      # Maze2D: environment steps in the stream
n_demos: null      # KUKA: number of valid demonstrations
workers: null      # parallel processes; null = all cores
overrides:
  n_steps: ${n_steps}
  n_demos: ${n_demos}
  workers: ${workers}
