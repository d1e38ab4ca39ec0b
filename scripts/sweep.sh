#!/usr/bin/env bash
# The report's sweep (issue 13): 4 beta x 4 seeds L2B-SARL + 4 SARL of the recipe of config/train.yaml (the fast
# recipe, docs/results.md §T) on a local Ray, then its tables into docs/sweep_fast, the bundled models of all four
# beta (and sarl_sweep.pt) by the rule of l2b_nav/sweep/publish.py, and the report.
# Evaluation plan: the final table of train (500 test cases per N) is the test stage; 100 validation cases per N
# from case 2000; the robustness grid on 100 test cases per N in the three worlds where a beep may fail (the
# report takes the paper's world from the test table, so the grid does not measure it again).
# Projected at about 2.4 h on the 2-core machine with nothing else running, on a host with bf16 in hardware (AMX,
# docs/results.md §T), 7-8 h on the Skylake-SP host of §U (no bf16 in hardware, fp32; measured per run in §V);
# it resumes (runs/ is not kept from one session to the next: see below).
# Usage: scripts/sweep.sh [SWEEP_DIR] [TIME_BUDGET_S]   (default runs/sweep_fast, no budget)
# A session too short for the whole grid: give it a budget in seconds (e.g. 9000 for 2.5 h, leaving the time the
#   export needs): the sweep starts only runs expected to finish in it (sweep --time-budget), and when runs are
#   left the script exports what is finished to docs/sweep_fast instead of bundling; commit docs/sweep_fast. The
#   export keeps the weights of each beta's run the rule chooses so far, and the next session's first line below
#   brings every finished run back.
#
# The pooled recipe's sweep (docs/sweep_pool, docs/report_pool of §P) is the same grid with the TD update before §T,
# validation from the start and the evaluation plan of then:
#   --set response_pooling=0.1 --val-cases 200 --robustness-args='--worlds bar --stream test --cases 200'
#   plus, in a new folder, pack_humans=false bf16_learning=false batch_size=100 grad_steps_per_step=4
#   target_update_steps=500 val_from=0 (runs/sweep_pool itself was made before those keys had these defaults).
source "$(dirname "$0")/_lib.sh"
out=${1:-runs/sweep_fast}
budget=()
if [ -n "${2:-}" ]; then budget=(--time-budget "$2"); fi
grid=(--policy l2b_sarl sarl --beta 0.1 0.2 0.3 0.4 --seeds 0 1 2 3 --val-cases 100 --val-first-case 2000
      --robustness --robustness-args='--worlds evac_c0.5 steer_c1.0 nobody_c0.0 --stream test --cases 100')
# a new checkout has no runs/: put back the exported runs (weights sha256-checked where the export or
# l2b_nav/models has them, the others archived: done, tables only); runs left: export the finished ones, stop
sweep_or_export "$out" docs/sweep_fast
# bundle first: the export then keeps no second copy of a bundled choice's weights. beta 0.2 stays the rule's
# choice among the four seeds of docs/sweep_fastval (the same recipe, chosen on 200 validation cases per N instead
# of 100; issue 11's bar grids measure it): decided on 2026-12-20 before this sweep's last beta 0.2 seed was
# trained (docs/results.md §V). The pooled sweep's SARL is kept for docs/report_pool's figures.
# Since docs/results.md §Y the bundled L2B-SARL models are those of scripts/sweep_outcomes.sh (the fast recipe's
# choices are kept as l2b_sarl_beta<B>_fast.pt): these bundling lines, which installed them here on 2026-12-19,
# run only with SWEEP_FAST_BUNDLE=1, so that re-running the sweep does not put a second recipe among the four.
if [ "${SWEEP_FAST_BUNDLE:-0}" = 1 ]; then
  record=(--bundle-record docs/sweep_fast/bundled.json)
  $py -m l2b_nav sweep --out "$out" --bundle 0.1 0.3 0.4 "${record[@]}"
  $py -m l2b_nav sweep --out "$out" --bundle-sarl --bundle-keep pooled "${record[@]}"
  # the test tables of the newly bundled files, as docs/eval keeps one per bundled model (train's own final table)
  for b in 0.1 0.3 0.4; do $py -m l2b_nav eval --policy l2b_sarl --beta "$b" --stored --json "docs/eval/l2b_sarl_beta$b.json"; done
fi
$py -m l2b_nav sweep --out "$out" --export docs/sweep_fast
$py -m l2b_nav report --paper docs/sweep_fast --out docs/report
