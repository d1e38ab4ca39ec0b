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
# test grids (reporting only): bar worlds on 500 cases per N, held-out worlds on 200. The bundled beta = 0.2
# (the fast recipe, results §T), the two bundled before it (§P, §R), the paper-world model and SARL.
d=docs/eval/robustness
m=l2b_nav/models
for pair in "l2b_sarl_beta0.2:--beta 0.2" "l2b_sarl_beta0.2_pooled:--model $m/l2b_sarl_beta0.2_pooled.pt" \
            "l2b_sarl_beta0.2_unpooled:--model $m/l2b_sarl_beta0.2_unpooled.pt" \
            "l2b_sarl_beta0.2_paperworld:--model $m/l2b_sarl_beta0.2_paperworld.pt"; do
  grid --policy l2b_sarl ${pair#*:} --worlds bar --cases 500 --json "$d/${pair%%:*}_bar.json"
  grid --policy l2b_sarl ${pair#*:} --worlds evac_c0.25 steer_c0.5 gaussian_c1.0 --cases 200 --json "$d/${pair%%:*}_held_out.json"
done
grid --policy sarl --cases 500 --json "$d/sarl.json"  # SARL never beeps: one world stands for all
# response pooling at decision time on the model bundled before (results §R⁗): validation grids, then the
# validation winner's test grids (the prior-0.0 and trained-variant files of §R′ are written as their section says)
old=$m/l2b_sarl_beta0.2_unpooled.pt
for p in 0.1 0.25 1; do
  grid --policy l2b_sarl --model "$old" --worlds bar --stream val --first-case 2000 --cases 200 --response-pooling "$p" \
       --json "$d/selection/seed2_pool${p}_val.json"
done
$py -m l2b_nav report --rank "$d"/selection/seed2_val.json "$d"/selection/seed2_pool*_val.json "$out/sarl_val.json"
grid --policy l2b_sarl --model "$old" --worlds bar --cases 500 --response-pooling 0.1 --json "$d/l2b_sarl_beta0.2_unpooled_pool0.1_bar.json"
grid --policy l2b_sarl --model "$old" --worlds evac_c0.25 steer_c0.5 gaussian_c1.0 --cases 200 --response-pooling 0.1 \
     --json "$d/l2b_sarl_beta0.2_unpooled_pool0.1_held_out.json"
# the bundled beta = 0.1, 0.3 and 0.4 (the fast recipe's sweep, results §V) on the same test grid
for b in 0.1 0.3 0.4; do grid --policy l2b_sarl --beta "$b" --worlds bar --cases 500 --json "$d/l2b_sarl_beta${b}_bar.json"; done
# the freezing-robot guard (results §W): its window chosen on validation among 1, 2 and 4 s (the bar, then mean
# success, then the longer window), SARL with the same guard beside it, then the test grids of both
for w in 1 2 4; do
  grid --policy l2b_sarl --beta 0.2 --worlds bar --stream val --first-case 2000 --cases 200 --stall-window "$w" \
       --json "$d/selection/fast_s0_stall${w}_val.json"
done
grid --policy sarl --worlds bar --stream val --first-case 2000 --cases 200 --stall-window 2 \
     --json "$d/selection/sarl_stall2_val.json"
grid --policy l2b_sarl --beta 0.2 --worlds bar --cases 500 --stall-window 2 --json "$d/l2b_sarl_beta0.2_stall2_bar.json"
grid --policy sarl --worlds bar --cases 500 --stall-window 2 --json "$d/sarl_stall2.json"
$py -m l2b_nav report "$d/l2b_sarl_beta0.2_stall2_bar.json" "$d/l2b_sarl_beta0.2_bar.json" "$d/sarl_stall2.json" \
    --out "$d/stall_tables.md"
# the other bundled models with and without the guard, on validation: beta = 0.1, 0.3 and 0.4 (results §W; with
# these the guard became the policy node's default)
for b in 0.1 0.3 0.4; do
  for w in 0 2; do
    grid --policy l2b_sarl --beta "$b" --worlds bar --stream val --first-case 2000 --cases 200 --stall-window "$w" \
         --json "$d/selection/beta$b$([ "$w" = 0 ] || echo _stall$w)_val.json"
  done
done
# the goal tie-break (results §W): its margin chosen on validation among 0.005, 0.01 and 0.02 with the guard on
# (the bar, then mean success), then the test grids of the deployed setting (guard and tie-break), and the held-out
# worlds with the guard alone and with both
for m in 0 0.005 0.01 0.02; do  # 0: the guard alone, again with this code (fast_s0_stall2_val.json predates a6c2817)
  grid --policy l2b_sarl --beta 0.2 --worlds bar --stream val --first-case 2000 --cases 200 --stall-window 2 \
       --goal-tiebreak "$m" --json "$d/selection/fast_s0_stall2_tie${m}_val.json"
done
$py -m l2b_nav report --rank "$d"/selection/fast_s0_stall2_tie*_val.json "$d/selection/sarl_val.json"
grid --policy l2b_sarl --beta 0.2 --worlds bar --cases 500 --stall-window 2 --goal-tiebreak 0.01 \
     --json "$d/l2b_sarl_beta0.2_stall2_tie0.01_bar.json"
held="evac_c0.25 steer_c0.5 gaussian_c1.0"
grid --policy l2b_sarl --beta 0.2 --worlds $held --cases 200 --stall-window 2 --goal-tiebreak 0.01 \
     --json "$d/l2b_sarl_beta0.2_stall2_tie0.01_held_out.json"
grid --policy l2b_sarl --beta 0.2 --worlds $held --cases 200 --stall-window 2 --json "$d/l2b_sarl_beta0.2_stall2_held_out.json"
# the other bundled models in the deployed setting, and beta = 0.3 with the guard alone (results §W)
for b in 0.1 0.3 0.4; do
  grid --policy l2b_sarl --beta "$b" --worlds bar --cases 500 --stall-window 2 --goal-tiebreak 0.01 \
       --json "$d/l2b_sarl_beta${b}_stall2_tie0.01_bar.json"
done
grid --policy l2b_sarl --beta 0.3 --worlds bar --cases 500 --stall-window 2 --json "$d/l2b_sarl_beta0.3_stall2_bar.json"
$py -m l2b_nav report "$d"/*_bar.json "$d/sarl.json" --out "$d/bar_tables.md"
# the four-seed comparison of results §P on validation: the recipe before pooling with pooling 0.1 at decision
# time against the pooled recipe (seeds 0 and 2 of each are the files above and of §R⁗ / §S′; SWEEP dirs of
# scripts/sweep.sh and of the sweep before pooling)
for s in 1 3; do
  grid --policy l2b_sarl --model runs/sweep/l2b_sarl_b0.2_s$s/model.pt --worlds bar --stream val --first-case 2000 \
       --cases 200 --response-pooling 0.1 --json "$d/selection/unpooled_seed${s}_pool0.1_val.json"
done
for s in 0 1 2 3; do
  grid --policy l2b_sarl --model runs/sweep_pool/l2b_sarl_b0.2_s$s/model.pt --worlds bar --stream val --first-case 2000 \
       --cases 200 --json "$d/selection/pooled_seed${s}_val.json"
done
# results §X: four training-side tries at the speed criteria (seed 0 of the fast recipe, one or two keys changed;
# seeds 1 and 2 of the last), each kept as an ablation file under l2b_nav/models/ (these lines re-train them into
# $out/try_*; train is deterministic, so the grids below name the same weights), judged on the validation grid of
# the deployed setting, then the test grid of the candidate (seed 0, the bundled model's seed)
m=l2b_nav/models
try() { $py -m l2b_nav train --policy l2b_sarl --beta 0.2 --seed "$1" --out "$out/try_$2" --quiet --set "${@:3}"; }
try 0 mixpaper50 'env_mix=[{}, {compliance: 0.5}, {}, {compliance: 0.0}, {}, {reaction: steer}]'
try 0 trainprior0.5 compliance_prior=0.5
try 0 outcomes beep_outcomes=true
for s in 0 1 2; do try "$s" "outcomes_prior0.5_s$s" beep_outcomes=true compliance_prior=0.5; done
for f in mixpaper50 trainprior0.5 outcomes outcomes_prior0.5 outcomes_prior0.5_seed1 outcomes_prior0.5_seed2; do
  grid --policy l2b_sarl --model "$m/l2b_sarl_beta0.2_$f.pt" --worlds bar --stream val --first-case 2000 --cases 200 \
       --stall-window 2 --goal-tiebreak 0.01 --json "$d/selection/try_${f}_val.json"
done  # (all but try_outcomes_val.json were run from the run folders before the copy: the same files, the same sha256)
$py -m l2b_nav report --rank "$d"/selection/try_*_val.json "$d/selection/fast_s0_stall2_tie0.01_val.json" \
    "$d/selection/sarl_val.json"
grid --policy l2b_sarl --model "$m/l2b_sarl_beta0.2_outcomes_prior0.5.pt" --worlds bar --cases 500 --stall-window 2 \
     --goal-tiebreak 0.01 --json "$d/l2b_sarl_beta0.2_outcomes_prior0.5_stall2_tie0.01_bar.json"
# results §Y: the test grids of seed 1, the seed the bundling rule picks (the bundled beta = 0.2 since §Y, the same
# weights), bar worlds and held-out worlds in the deployed setting
for pair in "bar:--worlds bar --cases 500" "held_out:--worlds evac_c0.25 steer_c0.5 gaussian_c1.0 --cases 200"; do
  grid --policy l2b_sarl --model "$m/l2b_sarl_beta0.2_outcomes_prior0.5_seed1.pt" ${pair#*:} --stall-window 2 \
       --goal-tiebreak 0.01 --json "$d/l2b_sarl_beta0.2_outcomes_prior0.5_seed1_stall2_tie0.01_${pair%%:*}.json"
done
$py -m l2b_nav report "$d"/*_bar.json "$d/sarl.json" --out "$d/bar_tables.md"
