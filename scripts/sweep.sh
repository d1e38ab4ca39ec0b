#!/usr/bin/env bash
# Reproduce docs/sweep and docs/report (issue 13): the 4 beta x 4 seeds L2B-SARL + 4 SARL sweep of the
# robust recipe (config/train.yaml) on a local Ray, then its tables into docs/sweep, the bundled models
# of all four beta by the rule of l2b_nav/sweep/publish.py, and the report.
# About 27 min per run with 2 runs side by side on the 2-core machine (docs/results.md §S); it resumes.
# Usage: scripts/sweep.sh [SWEEP_DIR]   (default runs/sweep)
source "$(dirname "$0")/_lib.sh"
out=${1:-runs/sweep}
$py -m l2b_nav sweep --out "$out" --policy l2b_sarl sarl --beta 0.1 0.2 0.3 0.4 --seeds 0 1 2 3 \
    --val-cases 200 --val-first-case 2000 \
    --robustness --robustness-args='--worlds bar --stream test --cases 200' --num-cpus 2 --cpus-per-run 1
$py -m l2b_nav sweep --out "$out" --export docs/sweep
$py -m l2b_nav sweep --out "$out" --bundle 0.1 0.2 0.3 0.4 --bundle-record docs/sweep/bundled.json
$py -m l2b_nav report --paper docs/sweep --out docs/report
