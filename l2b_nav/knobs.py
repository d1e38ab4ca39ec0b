"""``python -m l2b_nav.knobs``: count what a user can set (each verb's options, training and environment keys,
the nodes' parameters), and check none of them is on the committed list of removed knobs
(``docs/removed_knobs.json``). ``--json OUT`` writes the counts."""
from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

from . import PACKAGE_DIR

REMOVED = PACKAGE_DIR.parent / "docs" / "removed_knobs.json"


def verb_options() -> dict[str, list[str]]:
    """Every verb's long options (its ``--help``), sub-verbs of ``bench`` included."""
    from .__main__ import VERBS, build_parser

    out = {}
    for verb in VERBS:
        parser = build_parser(verb)
        sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction)).choices[verb]
        stack, opts = [sub], set()
        while stack:
            p = stack.pop()
            for action in p._actions:
                if isinstance(action, argparse._SubParsersAction):
                    stack.extend(action.choices.values())
                opts.update(o for o in action.option_strings if o.startswith("--") and o != "--help")
        out[verb] = sorted(opts)
    return out


def knobs() -> dict[str, list[str]]:
    """What a user can set, by where: ``verb:<name>`` options, ``train_keys``, ``env_keys``, node parameters."""
    from .learn.train import TrainConfig
    from .ros.params import POLICY_SPECS, SIM_SPECS
    from .sim.config import EnvConfig

    out = {f"verb:{k}": v for k, v in verb_options().items()}
    out["train_keys"] = sorted(f.name for f in dataclasses.fields(TrainConfig))
    out["env_keys"] = sorted(f.name for f in dataclasses.fields(EnvConfig))
    out["policy_params"] = sorted(POLICY_SPECS)
    out["crowd_sim_params"] = sorted(SIM_SPECS)  # the node's own; it also takes every env key
    return out


def still_present(removed: dict[str, list[str]], present: dict[str, list[str]]) -> list[str]:
    """Removed knobs that still exist: ``where name`` for each (``verb:*`` entries are checked in every verb)."""
    found = []
    for where, names in removed.items():
        places = [k for k in present if k.startswith("verb:")] if where == "verb:*" else [where]
        for place in places:
            found += [f"{place} {name}" for name in names if name in present.get(place, [])]
    return found


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m l2b_nav.knobs", description=__doc__)
    p.add_argument("--json", type=Path, default=None, help="write the counts here")
    args = p.parse_args(argv)
    present = knobs()
    counts = {k: len(v) for k, v in present.items()}
    counts["total"] = sum(counts.values())
    for k, n in counts.items():
        print(f"{k:<20} {n}")
    back = still_present(json.loads(REMOVED.read_text())["removed"], present)
    if args.json:
        args.json.write_text(json.dumps({"counts": counts, "knobs": present}, indent=1) + "\n")
    if back:
        print("removed knobs that are back: " + ", ".join(back), file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
