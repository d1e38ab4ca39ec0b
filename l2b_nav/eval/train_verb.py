"""``python -m l2b_nav train``: ``learn.train`` (imitation, then V-learning), then the final test table.

The table is the deployed robot's (the policy node's guards on, as ``eval`` with no flags) on test cases
0..final_eval_cases-1; it is written into the model's metadata (``evaluation``) after training returns, so
that training itself never imports ``eval``.
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from ..cli_args import parse_key_values
from ..learn.planner import load_planner
from ..learn.train import DEFAULT_CONFIG, POLICIES, TrainConfig, apply_sets, new_run_config, train
from ..sim.metrics import format_table
from .cli import evaluate_planner


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--policy", choices=POLICIES, default=None, help="sarl (9 actions) or l2b_sarl (17, beeps)")
    p.add_argument("--beta", type=float, default=None, help="path-clearing penalty factor of Eq. (7)")
    p.add_argument("--out", type=Path, required=True, help="run directory (model.pt, model.json, log.csv)")
    p.add_argument("--config", type=Path, default=DEFAULT_CONFIG,
                   help="training YAML (default config/train.yaml, the shipped recipe)")
    p.add_argument("--seed", type=int, default=None)
    p.add_argument("--rl-episodes", type=int, default=None, help="override rl_episodes")
    p.add_argument("--il-episodes", type=int, default=None, help="override il_episodes")
    p.add_argument("--final-eval-cases", type=int, default=None, help="test cases per N for the final table")
    p.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE",
                   help="override any training key (YAML value), e.g. --set num_envs=16 env.reaction=gaussian")
    p.add_argument("--resume", action="store_true", help="continue the run in --out from its last checkpoint")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--workers", type=int, default=None,
                   help="processes of the final table (default: all cores; its figures do not depend on it)")


def resumed_config(out: Path, sets: dict) -> TrainConfig:
    """The config a ``--resume`` of ``out`` goes on with (its config.json), or a one-line error."""
    saved = json.loads((out / "config.json").read_text())
    try:
        return apply_sets(TrainConfig(**saved), sets)
    except TypeError as exc:  # a run of a recipe with keys this code no longer has
        raise ValueError(f"--resume {out}: its config.json does not fit this code ({exc}); start a new run") from None


def final_table(model: Path, cfg: TrainConfig, workers: int | None) -> dict:
    """The deployed robot's test table of the trained ``model``, written into its metadata; returns it."""
    planner = load_planner(cfg.policy, None, model)
    t0 = time.time()
    table = evaluate_planner(planner, cfg.final_eval_densities, cfg.final_eval_cases, first_case=0, workers=workers)
    print(format_table(table, "final evaluation (test cases, the deployed robot)"), flush=True)
    planner.save(model, {"evaluation": table, "final_eval_s": round(time.time() - t0, 1),
                         "final_eval_guards": {"stall_window": planner.stall_window,
                                               "goal_tiebreak": planner.goal_tiebreak}})
    return table


def main(args: argparse.Namespace) -> int:
    overrides = {"policy": args.policy, "beta": args.beta, "seed": args.seed, "rl_episodes": args.rl_episodes,
                 "il_episodes": args.il_episodes, "final_eval_cases": args.final_eval_cases}
    sets = parse_key_values(args.set, "--set")
    if args.resume and (args.out / "config.json").is_file():
        cfg = resumed_config(args.out, sets)
    else:
        cfg = new_run_config(args.config, sets, **overrides)
    if args.workers is not None and args.workers < 1:
        raise ValueError(f"--workers {args.workers} is invalid: expected an integer >= 1")
    model = train(cfg, args.out, resume=args.resume, progress=not args.quiet)
    if cfg.final_eval_cases > 0:
        final_table(model, cfg, args.workers)
    return 0
