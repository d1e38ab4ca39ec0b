"""``python -m l2b_nav <verb>``: train, eval, report, bench, demo."""
from __future__ import annotations

import argparse
import importlib
import sys

#: verb -> (module with add_arguments(parser) and main(args), help)
VERBS = {
    "train": ("l2b_nav.eval.train_verb", "train SARL / L2B-SARL (imitation, then V-learning)"),
    "eval": ("l2b_nav.eval.cli", "evaluate a policy on the test cases (paper Table I)"),
    "robustness": ("l2b_nav.eval.robustness", "one model over worlds in which a beep may fail (compliance, steer)"),
    "report": ("l2b_nav.eval.report", "tables and figures from evaluation JSON files"),
    "sweep": ("l2b_nav.sweep.cli", "train + evaluate a policy x beta x seed grid on Ray (resumable)"),
    "bench": ("l2b_nav.bench.cli", "benchmarks: sim, train, ros"),
    "demo": ("l2b_nav.ros.launcher", "start crowd_sim + policy nodes and summarise episodes"),
}


def build_parser(verb: str | None = None) -> argparse.ArgumentParser:
    """The top-level parser; only the chosen verb's module is imported (fast --help)."""
    parser = argparse.ArgumentParser(prog="python -m l2b_nav", description=__doc__)
    sub = parser.add_subparsers(dest="verb", metavar="{" + ",".join(VERBS) + "}", required=True)
    for name, (module, help_) in VERBS.items():
        p = sub.add_parser(name, help=help_, description=help_)
        if name == verb:
            importlib.import_module(module).add_arguments(p)
            p.set_defaults(_module=module)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    verb = next((a for a in argv if not a.startswith("-")), None)
    args = build_parser(verb if verb in VERBS else None).parse_args(argv)
    try:
        return int(importlib.import_module(args._module).main(args) or 0)
    except ValueError as exc:  # bad input: one clear line, no traceback
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except Exception as exc:
        if type(exc).__name__ != "ModelError":  # a missing or corrupt model file: one line too
            raise
        print(f"error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
