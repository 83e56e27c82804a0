#!/bin/bash
# Table I's umaze KeyCond/hgpmp lower levels, evaluated with upper levels trained 8000 steps.
cd /work/main
declare -A UP=([0]=a46178e9f7434b2a950f90c2e86a673c [1]=5616359956e54bf0baf75fdf783fd718 [2]=aaa95025566b4e209f6dca814e10e77b)
while read -r method seed run; do
  OMP_NUM_THREADS=1 .venv/bin/hdiff-eval run=$run upper_run=${UP[$seed]} seed=$seed \
    mlflow_experiment=upper-diag n_tasks=100 2>&1 | grep "evaluation run"
done < results/cpu/upper_level/lowers.txt
