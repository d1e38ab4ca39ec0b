# Shared by the reproduction scripts (source it): repo root, the venv python, and one training run
# per directory, skipped when that directory already holds a model.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
py=.venv/bin/python
# every recipe before the robust one trained in the paper's world alone (evac, every pedestrian reacts)
# with a beep-trusting lookahead (docs/results.md §R)
PAPER_WORLD="env_mix=[] response_tracking=false response_feature=false"
# the fourth recipe (§4c/§4d, the paper-world model l2b_sarl_beta0.2_paperworld.pt)
FOURTH_RECIPE="$PAPER_WORLD"
# the recipes before the fourth clipped no value: the lookahead used V(s') as the network gives it
NO_BOUND="value_bound=false $PAPER_WORLD"
# the imitation of the first two recipes: the paper's Adam lr 0.01, demonstrations not kept for RL
PAPER_IL="il_lr=0.01 il_in_replay=false $NO_BOUND"
# the recipe of the first bundled models (2 TD updates per step, eps 0.5 -> 0.1, 50 validation cases)
FIRST_RECIPE="grad_steps_per_step=2 eps_end=0.1 val_cases=50 $PAPER_IL"
# the second recipe (docs/results.md §4): 4 TD updates per step, eps 0.5 -> 0.05
SECOND_RECIPE="grad_steps_per_step=4 eps_end=0.05 $PAPER_IL"
# the third recipe (§4b, the models bundled before the fourth): Adam lr 0.001 imitation kept in replay
THIRD_RECIPE="$NO_BOUND"

train_once() {  # train_once DIR [--set KEY=VALUE ...]: L2B-SARL beta=0.2 into DIR unless DIR/model.pt exists
  local dir=$1
  shift
  [ -f "$dir/model.pt" ] || $py -m l2b_nav train --policy l2b_sarl --beta 0.2 --out "$dir" --quiet "$@"
}

sweep_or_export() {  # sweep_or_export SWEEP_DIR EXPORT_DIR: the sweep of the caller's ${grid[@]} (${budget[@]})
  # after putting back the runs exported to EXPORT_DIR; with runs left (deferred by the budget, or failed) the
  # finished ones are exported to EXPORT_DIR for a later session and the script exits
  local out=$1 export=$2 rc=0 listing
  if [ -d "$export" ]; then $py -m l2b_nav sweep --out "$out" --restore "$export"; fi
  $py -m l2b_nav sweep --out "$out" "${grid[@]}" --num-cpus 2 --cpus-per-run 1 "${budget[@]}" || rc=$?
  listing=$($py -m l2b_nav sweep --out "$out" "${grid[@]}" --dry-run)
  if [ $rc -ne 0 ] || ! grep -q "^sweep .*: \([0-9]*\) runs, \1 done" <<<"$listing"; then
    $py -m l2b_nav sweep --out "$out" --export "$export"
    echo "$(basename "$0"): runs are left (see $out/sweep.json); exported the finished ones to $export" >&2
    exit $rc
  fi
}
