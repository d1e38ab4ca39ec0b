#!/usr/bin/env bash
# Reproduce the modelling-choice measurements of docs/results.md (each training run: ~10-15 min
# on 2 cores). Usage: scripts/ablations.sh [RUNS_DIR]   (default runs/ablations)
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-runs/ablations}
py=.venv/bin/python
mkdir -p "$out"
# 1) training variants of L2B-SARL beta=0.2 (default: evac reaction, R_s scaled by the time step,
#    surface distance, robot invisible); one factor changed at a time
declare -A variants=(
  [gaussian]="env.reaction=gaussian"
  [no_rs_scaling]="env.rs_time_scaling=false"
  [beep_center]="env.beep_distance=center"
  [visible]="env.robot_visible=true"
)
for name in "${!variants[@]}"; do
  [ -f "$out/$name/model.pt" ] || $py -m l2b_nav train --policy l2b_sarl --beta 0.2 --out "$out/$name" \
      --quiet --set ${variants[$name]} final_eval_cases=200
done
# 2) does the beep itself matter? the bundled model with its beeps suppressed / forced
for rule in never front; do
  $py -m l2b_nav eval --policy l2b_sarl --beta 0.2 --cases 200 --humans 5 10 15 20 \
      --beep-override $rule --json "$out/override_$rule.json"
done
# 3) the same model in a world with the paper's Gaussian reaction instead of the ERVO push
$py -m l2b_nav eval --policy l2b_sarl --beta 0.2 --cases 200 --env-set reaction=gaussian \
    --json "$out/world_gaussian.json"
# 4) privileged lookahead from the true simulator (CrowdNav query_env)
$py -m l2b_nav eval --policy l2b_sarl --beta 0.2 --cases 200 --query-env --json "$out/query_env.json"
