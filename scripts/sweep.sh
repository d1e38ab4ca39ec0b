#!/usr/bin/env bash
# Reproduce docs/sweep_pool and docs/report (issue 13): the 4 beta x 4 seeds L2B-SARL + 4 SARL sweep of the
# recipe of config/train.yaml (the robust recipe with response_pooling 0.1, docs/results.md §P) on a local
# Ray, then its tables into docs/sweep_pool, the bundled models of all four beta by the rule of
# l2b_nav/sweep/publish.py, and the report.
# About 24 min per run with 2 runs side by side on the 2-core machine (docs/results.md §P); it resumes.
# `--set response_pooling=0.1` is the default's value, named so that the folder's spec is the one
# docs/sweep_pool was made with (a folder made with other --set values is refused).
# The sweep of the recipe before it (response_pooling 0, docs/sweep, docs/report_unpooled, §S) is this
# command with --set response_pooling=0.0 and another folder.
# Usage: scripts/sweep.sh [SWEEP_DIR]   (default runs/sweep_pool)
source "$(dirname "$0")/_lib.sh"
out=${1:-runs/sweep_pool}
$py -m l2b_nav sweep --out "$out" --policy l2b_sarl sarl --beta 0.1 0.2 0.3 0.4 --seeds 0 1 2 3 \
    --set response_pooling=0.1 --val-cases 200 --val-first-case 2000 \
    --robustness --robustness-args='--worlds bar --stream test --cases 200' --num-cpus 2 --cpus-per-run 1
$py -m l2b_nav sweep --out "$out" --export docs/sweep_pool
$py -m l2b_nav sweep --out "$out" --bundle 0.1 0.2 0.3 0.4 --bundle-sarl --bundle-record docs/sweep_pool/bundled.json
$py -m l2b_nav report --paper docs/sweep_pool --out docs/report
