# @package experiment
# KUKA at cpu scale (merged over conf/experiment/cpu.yaml when task=kuka_tower): every
# lower level, of every method alike, trains 8000 steps at lr 1e-3 instead of 2000 at
# 2e-4; the upper level keeps cpu.yaml's schedule.  Pilots on seed 0 (results/cpu/README.md):
# at lr 2e-4 Diffuser planned 0 geometric successes at 2000 steps, 1 at 4000 and 4 at
# 8000, with its loss still halving every 2000 steps; at lr 1e-3 it planned 3 at 4000.
steps: 8000
lr: 1.0e-3
upper:
  lr: 2.0e-4
