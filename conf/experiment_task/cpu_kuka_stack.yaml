# @package experiment
# KUKA at cpu scale (merged over conf/experiment/cpu.yaml when task=kuka_stack): the lower
# levels get 4000 steps instead of 2000, every method alike.  Measured on seed 0: Diffuser
# planned no geometric success at 2000 steps and 3/100 at 6000 (results/cpu/README.md).
steps: 4000
