#!/usr/bin/env bash
# Reproduce the training-recipe runs of docs/results.md §4 (L2B-SARL beta=0.2; each run 10-15 min
# on 2 cores) and compare them on fresh validation cases (val stream 1000..1199, never seen in training).
# Usage: scripts/recipes.sh [RUNS_DIR]   (default runs/recipes)
source "$(dirname "$0")/_lib.sh"
out=${1:-runs/recipes}
mkdir -p "$out"
# name -> factors changed from config/train.yaml (gs = grad_steps_per_step, tu = target_update_steps)
declare -A runs=(
  [first_recipe]="$FIRST_RECIPE"
  [gs4]="eps_end=0.1"
  [gs4_e6k]="eps_end=0.1 rl_episodes=6000"
  [gs4_tu100]="eps_end=0.1 target_update_steps=100"
  [gs4_eps0.02]="eps_end=0.02"
  [e02_tu100]="eps_end=0.02 target_update_steps=100"
  [e02_tu250]="eps_end=0.02 target_update_steps=250"
  [e02_s1]="eps_end=0.02 seed=1"
  [e05]=""
  [e05_s1]="seed=1"
)
for name in "${!runs[@]}"; do
  train_once "$out/$name" ${runs[$name]:+--set ${runs[$name]}}
  $py -m l2b_nav eval --policy l2b_sarl --model "$out/$name/model.pt" --stream val --first-case 1000 \
      --cases 200 --json "$out/$name/val_1000.json"
done
