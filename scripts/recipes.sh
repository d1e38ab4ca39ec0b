#!/usr/bin/env bash
# Reproduce the training-recipe runs of docs/results.md §4, §4b, §4c and §4d (L2B-SARL beta=0.2; each run 10-15 min
# on 2 cores) and compare them on fresh validation cases (val stream 1000..1199, never seen in training).
# Usage: scripts/recipes.sh [RUNS_DIR]   (default runs/recipes)
source "$(dirname "$0")/_lib.sh"
out=${1:-runs/recipes}
mkdir -p "$out"
# name -> factors changed from config/train.yaml (gs = grad_steps_per_step, tu = target_update_steps);
# §4 runs pin the paper's imitation ($PAPER_IL), §4b runs are the stability study and the third recipe,
# §4c the current recipe
S2=$SECOND_RECIPE
declare -A runs=(
  [first_recipe]="$FIRST_RECIPE"
  [gs4]="$S2 eps_end=0.1"
  [gs4_e6k]="$S2 eps_end=0.1 rl_episodes=6000"
  [gs4_tu100]="$S2 eps_end=0.1 target_update_steps=100"
  [gs4_eps0.02]="$S2 eps_end=0.02"
  [e02_tu100]="$S2 eps_end=0.02 target_update_steps=100"
  [e02_tu250]="$S2 eps_end=0.02 target_update_steps=250"
  [e02_s1]="$S2 eps_end=0.02 seed=1"
  [e05]="$S2"
  [e05_s1]="$S2 seed=1"
  # §4b: seeds of the second recipe, CrowdNav's timeout rules, and the fixes
  [e05_s2]="$S2 seed=2"
  [e05_s3]="$S2 seed=3"
  [e05_s4]="$S2 seed=4"
  [drop_s4]="$S2 seed=4 timeouts=drop"
  [terminal_s4]="$S2 seed=4 timeouts=terminal"
  [terminal_s2]="$S2 seed=2 timeouts=terminal"
  [drop_s2]="$S2 seed=2 timeouts=drop"
  [ilr_s2]="il_lr=0.01 seed=2 $THIRD_RECIPE"
  [ilr_s4]="il_lr=0.01 seed=4 $THIRD_RECIPE"
  [new_s0]="$THIRD_RECIPE"
  [new_s1]="seed=1 $THIRD_RECIPE"
  [new_s2]="seed=2 $THIRD_RECIPE"
  [new_s4]="seed=4 $THIRD_RECIPE"
  # §4c: the fourth recipe (config/train.yaml before the robust recipe), value_bound on
  [vb_s0]="$FOURTH_RECIPE"
  [vb_s1]="seed=1 $FOURTH_RECIPE"
  [vb_s2]="seed=2 $FOURTH_RECIPE"
  [vb_s4]="seed=4 $FOURTH_RECIPE"
  # §4d: more seeds of the fourth recipe, and the TD-target clip experiment
  [vb_s3]="seed=3 $FOURTH_RECIPE"
  [vb_s5]="seed=5 $FOURTH_RECIPE"
  [vb_s6]="seed=6 $FOURTH_RECIPE"
  [vb_s7]="seed=7 $FOURTH_RECIPE"
  [td_s0]="td_value_bound=true $FOURTH_RECIPE"
  [td_s1]="seed=1 td_value_bound=true $FOURTH_RECIPE"
)
for name in "${!runs[@]}"; do
  train_once "$out/$name" ${runs[$name]:+--set ${runs[$name]}}
  $py -m l2b_nav eval --policy l2b_sarl --model "$out/$name/model.pt" --stream val --first-case 1000 \
      --cases 200 --json "$out/$name/val_1000.json"
done
# §4d selection: every fourth-recipe seed (and the TD-clip runs) on fresh val cases 2000-2499, 500 per N;
# SARL seeds are `train --policy sarl --seed S` with the defaults, evaluated the same way (--policy sarl)
for dir in "$out"/vb_s* "$out"/td_s*; do
  $py -m l2b_nav eval --policy l2b_sarl --model "$dir/model.pt" --stream val --first-case 2000 \
      --cases 500 --json "$dir/val_2000.json"
done
$py -m l2b_nav report --rank "$out"/vb_s*/val_2000.json
