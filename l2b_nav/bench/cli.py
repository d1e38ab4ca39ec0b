"""``python -m l2b_nav bench {sim,eval,train,ros,planner}``: print medians, optionally write JSON."""
from __future__ import annotations

import argparse
import importlib
import json
from pathlib import Path

TARGETS = {"sim": "l2b_nav.bench.sim", "eval": "l2b_nav.bench.eval", "train": "l2b_nav.bench.train",
           "ros": "l2b_nav.bench.ros", "planner": "l2b_nav.bench.planner"}
MODEL_TARGETS = ("planner", "ros")
BASELINE_TARGETS = ("sim", "eval", "ros")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("target", choices=sorted(TARGETS), help="what to measure")
    p.add_argument("--json", type=Path, default=None, help="also write the figures to this JSON file")
    p.add_argument("--repeats", type=int, default=5, help="runs per figure; the median is reported")
    p.add_argument("--quick", action="store_true", help="shorter runs (smoke test)")
    p.add_argument("--model", type=Path, default=None,
                   help="planner, ros: an L2B-SARL model file to measure instead of the bundled beta = 0.2")
    p.add_argument("--baseline", type=Path, default=None,
                   help="sim, eval, ros: also time this source tree of l2b_nav (e.g. a git worktree of efec798), runs "
                        "alternating")
    p.add_argument("--faults", action="store_true",
                   help="ros: the robot feed only, 10 goals at N = 20, with crowd_sim injecting sensor range 4 m, "
                        "noise 0.05 m, 10 %% misses and the command 0.25 s late")
    p.add_argument("--match", action="store_true",
                   help="ros: 10 cases at N = 20 on wall time through the robot feed against the offline robot loop "
                        "(eval --loop robot --latency 0.1): on how many the outcomes match")


def main(args: argparse.Namespace) -> int:
    if args.repeats < 1:
        raise ValueError(f"--repeats={args.repeats} is invalid: expected an integer >= 1")
    extra = {}
    if args.model is not None:
        if args.target not in MODEL_TARGETS:
            raise ValueError(f"--model is invalid for bench {args.target}: only {' and '.join(MODEL_TARGETS)} "
                             "measure a model; drop --model")
        if not args.model.is_file():
            raise ValueError(f"--model {args.model} is not a file: give an l2b_sarl model file (.pt)")
        extra["model"] = args.model
    if getattr(args, "baseline", None) is not None:
        if args.target not in BASELINE_TARGETS:
            raise ValueError(f"--baseline is invalid for bench {args.target}: only bench "
                             f"{', '.join(BASELINE_TARGETS[:-1])} and {BASELINE_TARGETS[-1]} compare trees")
        extra["baseline"] = args.baseline
    for flag, what in (("faults", "injects faults"), ("match", "compares with the offline loop")):
        if getattr(args, flag, False):
            if args.target != "ros":
                raise ValueError(f"--{flag} is invalid for bench {args.target}: only bench ros {what}; drop --{flag}")
            extra[flag] = True
    result = importlib.import_module(TARGETS[args.target]).run(repeats=args.repeats, quick=args.quick, **extra)
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result, indent=2) + "\n")
        print(f"wrote {args.json}")
    return 0
