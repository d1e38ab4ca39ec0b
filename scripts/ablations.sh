#!/usr/bin/env bash
# Reproduce the modelling-choice measurements of docs/results.md §2-3 (each training run: ~10-15 min
# on 2 cores). They were made with the first recipe, pinned here; the shipped recipe is in §4.
# Usage: scripts/ablations.sh [RUNS_DIR]   (default runs/ablations)
source "$(dirname "$0")/_lib.sh"
out=${1:-runs/ablations}
mkdir -p "$out"
# 1) training variants of L2B-SARL beta=0.2 (default: evac reaction, R_s scaled by the time step,
#    centre distance for the beta term, robot invisible); one factor changed at a time
declare -A variants=(
  [first_recipe]=""
  [gaussian]="env.reaction=gaussian env.beep_distance=surface"
  [no_rs_scaling]="env.rs_time_scaling=false env.beep_distance=surface"
  [surface]="env.beep_distance=surface"
  [visible]="env.robot_visible=true"
  [no_beep_prediction]="predict_beep=false"
)
for name in "${!variants[@]}"; do
  train_once "$out/$name" --set $FIRST_RECIPE ${variants[$name]}
done
# 2-4) the shipped model and the first-recipe model: beeps suppressed / forced, a world with the
#      paper's Gaussian reaction instead of the ERVO push, the privileged query_env lookahead
for model in "" "$out/first_recipe/model.pt"; do
  tag=$([ -z "$model" ] && echo shipped || echo first_recipe)
  m=${model:+--model $model}
  for rule in never front; do
    $py -m l2b_nav eval --policy l2b_sarl $m --cases 200 --humans 10 15 20 \
        --beep-override $rule --json "$out/${tag}_override_$rule.json"
  done
  $py -m l2b_nav eval --policy l2b_sarl $m --cases 200 --env-set reaction=gaussian \
      --json "$out/${tag}_world_gaussian.json"
  $py -m l2b_nav eval --policy l2b_sarl $m --cases 100 --humans 10 20 --query-env \
      --json "$out/${tag}_query_env.json"
done
