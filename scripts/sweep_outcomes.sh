#!/usr/bin/env bash
# The bundled recipe since docs/results.md §Y (issue 11): the fast recipe of config/train.yaml with the
# beep_outcomes lookahead and compliance_prior 0.5 (`train --set beep_outcomes=true compliance_prior=0.5`), swept
# over beta 0.1-0.4 x seeds 0-3 (seeds 0-1 in §Y, seed 2 in §Z, seed 3 in §AA; it resumes), then the four
# bundled L2B-SARL models by the rule of l2b_nav/sweep/publish.py (the fast recipe's four kept as
# l2b_sarl_beta<B>_fast.pt), their test tables, the export to docs/sweep_outcomes, the
# report (docs/report_outcomes) and the bar grids of the newly bundled models in the deployed setting.
# Evaluation plan as scripts/sweep.sh: train's final table (500 test cases per N) is the test stage, 100 validation
# cases per N from case 2000, the robustness grid on 100 test cases per N in the three worlds where a beep may fail.
# About 4.5 h on the 2-core machine, two runs side by side (docs/results.md §Y: seeds 0-1, 7,697 s; §Z: seed 2,
# 4,093 s; §AA: seed 3, 4,298 s beside other jobs); it resumes.
# Usage: scripts/sweep_outcomes.sh [SWEEP_DIR] [TIME_BUDGET_S]   (default runs/sweep_outcomes, no budget)
# Seeds 0-2 of beta 0.2 were trained by hand first (scripts/robustness.sh, results §X) and adopted
# (`sweep --adopt runs/.../op05_s0 ...`): the same config as the grid point, so the same weights (train is
# deterministic); run from a new checkout without docs/sweep_outcomes, the grid trains them itself.
source "$(dirname "$0")/_lib.sh"
out=${1:-runs/sweep_outcomes}
budget=()
if [ -n "${2:-}" ]; then budget=(--time-budget "$2"); fi
grid=(--policy l2b_sarl --beta 0.1 0.2 0.3 0.4 --seeds 0 1 2 3 --set beep_outcomes=true compliance_prior=0.5
      --val-cases 100 --val-first-case 2000
      --robustness --robustness-args='--worlds evac_c0.5 steer_c1.0 nobody_c0.0 --stream test --cases 100')
sweep_or_export "$out" docs/sweep_outcomes
$py -m l2b_nav sweep --out "$out" --bundle 0.1 0.2 0.3 0.4 --bundle-keep fast \
    --bundle-record docs/sweep_outcomes/bundled.json
for b in 0.1 0.2 0.3 0.4; do  # the fast recipe's tables stay beside its kept files
  [ -f "docs/eval/l2b_sarl_beta${b}_fast.json" ] || cp "docs/eval/l2b_sarl_beta$b.json" "docs/eval/l2b_sarl_beta${b}_fast.json"
  $py -m l2b_nav eval --policy l2b_sarl --beta "$b" --stored --json "docs/eval/l2b_sarl_beta$b.json"
done
$py -m l2b_nav sweep --out "$out" --export docs/sweep_outcomes
$py -m l2b_nav report --paper docs/sweep_outcomes --out docs/report_outcomes
# issue 11's bar grids (500 test cases per N, the deployed setting) of the newly bundled models; beta = 0.2 is
# seed 1 (l2b_sarl_beta0.2_outcomes_prior0.5_seed1.pt, the same weights; its grids are written by robustness.sh)
d=docs/eval/robustness
for b in 0.1 0.3 0.4; do
  $py -m l2b_nav robustness --policy l2b_sarl --beta "$b" --worlds bar --cases 500 --stall-window 2 \
      --goal-tiebreak 0.01 --json "$d/l2b_sarl_beta${b}_outcomes_prior0.5_stall2_tie0.01_bar.json"
done
$py -m l2b_nav report "$d"/*_bar.json "$d/sarl.json" --out "$d/bar_tables.md"
