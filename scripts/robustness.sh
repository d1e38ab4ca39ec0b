#!/usr/bin/env bash
# Reproduce docs/results.md §R (worlds in which a beep may fail): train the robust recipe
# (config/train.yaml) for the given seeds, select among them on validation grids, then write the test
# grids of docs/eval/robustness/ for the bundled models. Each training run is 15-25 min on 2 cores.
# Usage: scripts/robustness.sh [RUNS_DIR] [SEEDS...]   (default runs/robust, seeds 0 1)
source "$(dirname "$0")/_lib.sh"
out=${1:-runs/robust}
shift || true
seeds=${*:-0 1}
mkdir -p "$out" docs/eval/robustness
grid() { $py -m l2b_nav robustness "$@"; }
# selection: validation cases 2000-2199 (200 per N) of the four bar worlds, SARL beside (report --rank)
grid --policy sarl --worlds bar --stream val --first-case 2000 --cases 200 --json "$out/sarl_val.json"
for s in $seeds; do
  [ -f "$out/s$s/model.pt" ] || $py -m l2b_nav train --policy l2b_sarl --beta 0.2 --seed "$s" --out "$out/s$s" --quiet
  grid --policy l2b_sarl --model "$out/s$s/model.pt" --worlds bar --stream val --first-case 2000 --cases 200 \
       --json "$out/s$s/val_grid.json"
done
$py -m l2b_nav report --rank "$out"/s*/val_grid.json "$out/sarl_val.json"
# test grids (reporting only): bar worlds on 500 cases per N, held-out worlds on 200
d=docs/eval/robustness
for m in "l2b_sarl --beta 0.2" "l2b_sarl --model l2b_nav/models/l2b_sarl_beta0.2_paperworld.pt" "sarl"; do
  name=$(echo "$m" | tr -c 'a-z0-9.\n' '_' | sed 's/__*/_/g; s/_$//')
  grid --policy $m --worlds bar --cases 500 --json "$d/${name}_bar.json"
  grid --policy $m --worlds evac_c0.25 steer_c0.5 gaussian_c1.0 --cases 200 --json "$d/${name}_held_out.json"
done
# response pooling at decision time (results §R⁗): validation grids of the bundled model, then the
# validation winner's test grids (the prior-0.0 and trained-variant files of §R′ are written as their section says)
for p in 0.1 0.25 1; do
  grid --policy l2b_sarl --beta 0.2 --worlds bar --stream val --first-case 2000 --cases 200 --response-pooling "$p" \
       --json "$d/selection/seed2_pool${p}_val.json"
done
$py -m l2b_nav report --rank "$d"/selection/seed2_val.json "$d"/selection/seed2_pool*_val.json "$out/sarl_val.json"
grid --policy l2b_sarl --beta 0.2 --worlds bar --cases 500 --response-pooling 0.1 --json "$d/l2b_sarl_beta0.2_pool0.1_bar.json"
grid --policy l2b_sarl --beta 0.2 --worlds evac_c0.25 steer_c0.5 gaussian_c1.0 --cases 200 --response-pooling 0.1 \
     --json "$d/l2b_sarl_beta0.2_pool0.1_held_out.json"
$py -m l2b_nav report "$d"/*_bar.json
