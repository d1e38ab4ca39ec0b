"""``python -m l2b_nav report --paper SRC [SRC ...]``: the paper's results section rebuilt from evaluation JSON.

Each SRC is a sweep folder (``sweep.json`` of ``python -m l2b_nav sweep``), a folder of JSON files written
by ``eval --json`` / ``robustness --json`` or one such file; ``make report`` gives the shipped recipe's sweep
(``docs/sweep_outcomes``) and the bundled SARL model's test table (``docs/eval/sarl.json``). The report goes
to ``--out`` (default ``docs/report/``): ``README.md`` with Table I beside the paper's numbers, Fig. 4 (beep
frequency and success against N, one line per beta, mean and spread over seeds), Fig. 5 (L2B-SARL and SARL
on the same test cases), Fig. 6 (a high-beep and a balanced episode), the crowd's cost against beta, and each
claim of Sec. V-B as reproduced / not reproduced / reversed, computed from the data by the rules of
``eval.claims``.

This module only orchestrates: ``eval.sources`` picks the tables (provenance by sha256, one training recipe),
``eval.stats`` holds the statistics, ``eval.claims`` the rules, ``eval.trajectories`` re-runs the episodes of
Fig. 5-6 from the model files whose sha256 the tables name (``eval.model_lookup`` finds them), written to
``trajectories.json``, which ``eval.figures`` draws; ``eval.page`` writes the Markdown.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from .claims import claims
from .figures import crowd_cost_figure, draw_episodes, fig4
from .model_lookup import REPO_ROOT, missing_model
from .page import page
from .sources import PAPER_WORLD, Record, best, group, label, load_sources, recipe_of
from .trajectories import pick_fig5, scan_fig6

__all__ = ["add_arguments", "main", "recipe_of"]  # recipe_of: read from here by train's tests


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--paper", type=Path, nargs="+", default=None, metavar="SRC",
                   help="paper report from one or more sweep folders, folders of eval/robustness JSON or JSON files "
                        "into --out (default docs/report); make report: the shipped recipe's sweep "
                        "docs/sweep_outcomes and the bundled SARL's docs/eval/sarl.json")
    p.add_argument("--scan-cases", type=int, default=100,
                   help="--paper: N = 20 test cases run per model for Fig. 6 and its claim")
    p.add_argument("--search-cases", type=int, default=30,
                   help="--paper: test cases searched per N for the Fig. 5 pair")


def why_no_model(what: str, groups: list[list[Record]]) -> str:
    """A note for a figure that cannot be drawn: which models it needs and, per group without a file here,
    the model the figure would show (the best training validation score), its sha256 and where to get it."""
    missing = []
    for recs in groups:
        if recs and best(recs) is None:
            chosen = max(recs, key=lambda r: r.val_score if r.val_score is not None else -1e9)
            missing.append(f"{label(chosen)}: " + missing_model(chosen.sha, chosen.source))
    return f"{what}; not found here" + (": " + "; ".join(missing) if missing else "") + "."


def main(args: argparse.Namespace) -> int:
    t0 = time.time()
    srcs = args.paper
    out = args.out or REPO_ROOT / "docs" / "report"
    for name in ("scan_cases", "search_cases"):
        if getattr(args, name) < 1:
            raise ValueError(f"--{name.replace('_', '-')} {getattr(args, name)} is invalid: expected an integer >= 1")
    records, excluded, kind = load_sources(srcs)
    if not records:
        raise ValueError(f"--paper {' '.join(map(str, srcs))}: no usable test table ({len(excluded)} files not "
                         f"used: {'; '.join(f'{f}: {w}' for f, w in excluded[:3])})")
    out.mkdir(parents=True, exist_ok=True)
    betas = sorted({r.beta for r in records if r.policy == "l2b_sarl" and r.beta is not None})
    worlds = [PAPER_WORLD] + sorted({r.world for r in records} - {PAPER_WORLD})
    figures = {"fig4": fig4(records, worlds, betas, out)}
    notes, episodes, scan = [], [], []
    l2b_group, sarl_group = group(records, "l2b_sarl", 0.2), group(records, "sarl")
    l2b, sarl = best(l2b_group), best(sarl_group)
    if l2b and sarl:
        episodes += pick_fig5(l2b, sarl, args.search_cases)
    else:
        notes.append(why_no_model("Fig. 5 needs the model files of L2B-SARL β=0.2 and SARL with the sha256 their "
                                  "tables name", [l2b_group, sarl_group]))
    high_group = group(records, "l2b_sarl", betas[0]) if betas else []
    high = best(high_group)
    if high and l2b:
        picked, scan = scan_fig6(high, l2b, args.scan_cases)
        episodes += picked
    else:
        notes.append(why_no_model("Fig. 6 needs the lowest-β and the β=0.2 L2B-SARL model files",
                                  [high_group, l2b_group]))
    for note in notes:
        print(f"warning: {note}", file=sys.stderr)
    from ..provenance import git_commit

    traj = {"format": 1, "written_by": "python -m l2b_nav report --paper", "commit": git_commit(),
            "rules": {"fig5": " ".join(pick_fig5.__doc__.split()).replace("``search``", str(args.search_cases)),
                      "fig6": " ".join(scan_fig6.__doc__.split()).replace("cases-1", str(args.scan_cases - 1))},
            "episodes": episodes, "scan": scan}
    (out / "trajectories.json").write_text(json.dumps(traj) + "\n")
    traj = json.loads((out / "trajectories.json").read_text())  # the figures are drawn from the file
    f5 = [e for e in traj["episodes"] if e["figure"] == "fig5"]
    if f5:
        order = [e for e in f5 if e["policy"] == "l2b_sarl"] + [e for e in f5 if e["policy"] == "sarl"]
        figures["fig5"] = draw_episodes(order, 4, out / "fig5_trajectories.png",
                                        [f"{label(e)} N={e['N']} case {e['case']}\n{e['outcome']} "
                                         f"{e['time']:.2f} s, {e['beeps']} beeps" for e in order])
    f6 = [e for e in traj["episodes"] if e["figure"] in ("fig6a", "fig6b")]
    if f6:
        figures["fig6"] = draw_episodes(f6, 2, out / "fig6_apc.png",
                                        [f"{tag}: {label(e)} N=20 case {e['case']}, {e['outcome']}\n"
                                         f"beeps on {100 * e['beep_fraction']:.0f} % of {e['steps']} steps"
                                         for tag, e in zip(("(a) high APC", "(b) balanced"), f6)])
    cost = crowd_cost_figure(records, betas, out)
    if cost:
        figures["crowd"] = cost
    found = claims(records, betas, traj["scan"])
    text = page(records, excluded, kind, srcs, betas, worlds, figures, found, traj, notes, time.time() - t0)
    (out / "README.md").write_text(text)
    (out / "claims.json").write_text(json.dumps(found, indent=2) + "\n")
    for p in [out / "README.md", out / "claims.json", out / "trajectories.json", *figures.values()]:
        print(f"wrote {p}")
    print(f"{time.time() - t0:.1f}s")
    return 0
