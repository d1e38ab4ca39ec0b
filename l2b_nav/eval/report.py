"""``python -m l2b_nav report``: Markdown tables (with the paper's Table I beside) and figures of eval JSON files,
the quality-bar ranking (``--rank``), robustness grids (``eval.robustness``), and with ``--paper`` the paper
report (``eval.paper``). The paper's numbers and the bar live in ``eval.reference``."""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from ..sim.metrics import selection_score, wilson
from .reference import PAPER, bar_checks

__all__ = ["PAPER", "bar_checks", "ranking", "markdown", "crowd_cell", "figures", "add_arguments", "main"]


def ranking(results: list[dict], names: list[str]) -> str:
    """Runs ordered by quality-bar criteria missed (fewest first), then by the validation score
    (model selection)."""
    rows = [(bar_checks(r), selection_score(r), name) for r, name in zip(results, names)]
    rows.sort(key=lambda x: (list(x[0].values()).count(False), -x[1]))  # fewest missed, then best score
    lines = ["| run | bar criteria met | score | missed |", "|---|---|---|---|"]
    for checks, score, name in rows:
        missed = ", ".join(k for k, ok in checks.items() if not ok) or "-"
        lines.append(f"| {name} | {sum(checks.values())}/{len(checks)} | {score:.3f} | {missed} |")
    return "\n".join(lines) + "\n"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("results", type=Path, nargs="*", help="JSON files written by `eval --json`")
    p.add_argument("--rank", action="store_true",
                   help="rank the files by quality-bar criteria missed, then score (select on --stream val files)")
    p.add_argument("--out", type=Path, default=None,
                   help="write the Markdown here (default: print); with --paper: the report folder (docs/report)")
    p.add_argument("--figures", type=Path, default=None, help="write success/beep-frequency PNGs here")
    p.add_argument("--pair", type=Path, nargs=2, metavar=("BEFORE", "AFTER"), default=None,
                   help="pair two eval/robustness JSON files or folders case by case (same model, world and N), "
                        "McNemar on success; exit 1 if a success rate falls significantly (e.g. docs/eval/deployed/"
                        "efec798 against a new folder)")
    from .paper import add_arguments as add_paper_arguments  # the paper report (Table I, Fig. 4-6, claims)

    add_paper_arguments(p)


def markdown(results: list[dict]) -> str:
    lines = ["| policy | β | N | success (95% CI) | collision | timeout | time (s) | beep % | discomfort % | "
             "crowd: reactions / overlaps / delay (s) | paper S / C / T / time |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in results:
        for n in sorted((k for k in r if k.isdigit()), key=int, reverse=True):
            row = r[n]
            lo, hi = row.get("success_ci95") or wilson(row["success"], row["cases"])
            paper = PAPER.get(r.get("policy"), {}).get(n)
            paper_s = " / ".join(f"{x:g}" for x in paper) if paper else "-"
            t = f"{row['time']:.2f}" if row["time"] is not None else "-"
            lines.append(f"| {r.get('policy')} | {r.get('beta') if r.get('beta') is not None else '-'} | {n} | "
                         f"{row['success']:.3f} ({lo:.3f}–{hi:.3f}) | {row['collision']:.3f} | "
                         f"{row['timeout']:.3f} | {t} | {100 * row['beep_frequency']:.2f} | "
                         f"{100 * row['discomfort_frequency']:.2f} | {crowd_cell(row)} | {paper_s} |")
    return "\n".join(lines) + "\n"


def crowd_cell(row: dict) -> str:
    """The crowd's cost of a table row (per episode), '-' for files written before it was measured."""
    if "crowd_delay" not in row:
        return "-"
    return f"{row['reactions']:.1f} / {row['human_overlaps']:.1f} / {row['crowd_delay']:.2f}"


def figures(results: list[dict], out: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for key, label in (("success", "success rate"), ("beep_frequency", "path-clearing frequency")):
        fig, ax = plt.subplots(figsize=(4.5, 3.2), dpi=120)
        for r in results:
            ns = sorted((k for k in r if k.isdigit()), key=int)
            name = r.get("policy") + (f" β={r['beta']}" if r.get("beta") is not None else "")
            ax.plot([int(n) for n in ns], [r[n][key] for n in ns], marker="o", label=name)
        ax.set_xlabel("number of pedestrians N")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
        path = out / f"{key}.png"
        fig.savefig(path, bbox_inches="tight")
        plt.close(fig)
        paths.append(path)
    return paths


def pair_main(args: argparse.Namespace) -> int:
    """``report --pair BEFORE AFTER``: the paired table (eval.pairing), printed or written to --out."""
    from . import pairing

    before, after = args.pair
    rows = pairing.pair(pairing.load(before), pairing.load(after))
    text = pairing.markdown(rows, str(before), str(after))
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text)
        print(f"wrote {args.out}")
    print(text)
    fell = [f"{r['world']} N = {r['n']}" for r in rows if r["significant"] and r["success_after"] < r["success_before"]]
    if fell:
        print("success fell significantly: " + ", ".join(fell), file=sys.stderr)
        return 1
    return 0


def main(args: argparse.Namespace) -> int:
    if args.pair is not None:
        return pair_main(args)
    if args.paper is not None:
        from .paper import main as paper_main

        return paper_main(args)
    if not args.results:
        raise ValueError("report needs evaluation JSON files (written by `eval --json`), or --paper SRC")
    results = []
    for path in args.results:
        try:
            results.append(json.loads(path.read_text()))
        except (OSError, json.JSONDecodeError) as exc:
            raise ValueError(f"cannot read evaluation JSON {path}: {exc}") from None
    from .robustness import grid_markdown, is_grid

    if all(is_grid(r) for r in results):  # robustness grids: one table per world, the robustness bar
        text = grid_markdown(results, [str(p) for p in args.results], rank=args.rank)
    elif any(is_grid(r) for r in results):
        raise ValueError("mix of robustness grids and eval files: report them separately")
    else:
        text = ranking(results, [str(p) for p in args.results]) if args.rank else markdown(results)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text)
        print(f"wrote {args.out}")
    else:
        print(text)
    if args.figures:
        for p in figures(results, args.figures):
            print(f"wrote {p}")
    return 0
