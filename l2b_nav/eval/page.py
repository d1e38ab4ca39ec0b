"""The report's Markdown page (``README.md`` of the report folder): the claims, Table I beside the paper's
numbers, the Fig. 4 tables per world, the figures with their rules, and the sources used and not used."""
from __future__ import annotations

from .reference import PAPER
from .sources import DENSITIES, Record, group, label
from .stats import stat


def table_one(records: list[Record]) -> str:
    lines = ["| method | N | success (95 % CI) | collision (95 % CI) | timeout (95 % CI) | time (s) | beep % | "
             "models × cases | paper S / C / T / time |", "|---|---|---|---|---|---|---|---|---|"]
    for policy, beta in (("l2b_sarl", 0.2), ("sarl", None)):
        recs = group(records, policy, beta)
        for n in sorted(DENSITIES, key=int, reverse=True):
            s = {k: stat(recs, n, k) for k in ("success", "collision", "timeout", "time", "beep_frequency")}
            if not s["success"]:
                continue

            def cell(x):
                ci = x.get("ci")
                return f"{x['mean']:.3f} ({ci[0]:.3f}–{ci[1]:.3f})" if ci else f"{x['mean']:.3f}"
            paper = " / ".join(f"{v:g}" for v in PAPER[policy][n])
            t = f"{s['time']['mean']:.2f}" if s["time"] else "-"
            lines.append(f"| {label(recs[0])} | {n} | {cell(s['success'])} | {cell(s['collision'])} | "
                         f"{cell(s['timeout'])} | {t} | {100 * s['beep_frequency']['mean']:.1f} | "
                         f"{len(recs)} × {s['success']['cases'] // len(recs)} | {paper} |")
    return "\n".join(lines)


def fig4_table(records: list[Record], betas: list[float], world: str) -> str:
    lines = ["| β | seeds | " + " | ".join(f"N={n}: beep % / success" for n in DENSITIES) + " |",
             "|---|---|" + "---|" * len(DENSITIES)]
    for beta in betas:
        recs = group(records, "l2b_sarl", beta, world)
        if not recs:
            continue
        cells = []
        for n in DENSITIES:
            f, s = stat(recs, n, "beep_frequency"), stat(recs, n, "success")
            cells.append(f"{100 * f['mean']:.1f} / {s['mean']:.3f}" + (f" ({s['min']:.3f}–{s['max']:.3f})"
                                                                       if s["k"] > 1 else "") if f and s else "-")
        lines.append(f"| {beta:g} | {len(recs)} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def page(records, excluded, kind, srcs, betas, worlds, figures, found, traj, notes, seconds) -> str:
    from ..provenance import git_commit

    prov = {"commit": git_commit()}
    lines = ["# L2B reproduction report", "",
             f"Written by `python -m l2b_nav report --paper {' '.join(map(str, srcs))}` from {kind} "
             f"(commit {prov['commit']}, "
             f"{seconds:.0f} s). Every number below comes from the JSON files listed under *Sources*, each naming "
             "its model by sha256; trajectories are in `trajectories.json`, the claims in `claims.json`.", ""]
    lines += ["## Claims of the paper (Sec. V-B) against these data", "",
              "| # | claim | rule | ours | verdict | figure |", "|---|---|---|---|---|---|"]
    for i, c in enumerate(found, 1):
        lines.append(f"| {i} | {c['claim']} | {c['rule']} | {c['evidence']} | **{c['verdict']}** | {c['figure']} |")
    lines += ["", "## Table I (test cases)", "",
              "Rates with a 95 % interval: Wilson for one model, Student t over models (seeds) otherwise. Paper: "
              "Table I of Nishimura & Yonetani (IROS 2020).", "", table_one(records), ""]
    lines += ["## Fig. 4: effect of β", "", "Mean over seeds; the band is the range over seeds (several seeds only).",
              "", "![Fig. 4](fig4_beta.png)", ""]
    for world in worlds:
        lines += [f"World **{world}**:", "", fig4_table(records, betas, world), ""]
    counts = {b: len(group(records, "l2b_sarl", b)) for b in betas}
    if any(k < 4 for k in counts.values()):
        lines += [f"Seeds per β here: {', '.join(f'β={b:g}: {k}' for b, k in counts.items())} (the issue asks "
                  "for ≥ 4: run `python -m l2b_nav sweep` and `report --paper SWEEP_DIR`).", ""]
    lines += ["## Fig. 5: L2B-SARL and SARL on the same test cases", ""]
    if "fig5" in figures:
        lines += [f"Rule: {traj['rules']['fig5']} Beeps are drawn as circles of radius r_b.", "",
                  "![Fig. 5](fig5_trajectories.png)", ""]
    lines += ["## Fig. 6: a high-beep and a balanced episode (N = 20)", ""]
    if "fig6" in figures:
        lines += [f"Rule: {traj['rules']['fig6']}", "", "![Fig. 6](fig6_apc.png)", ""]
    lines += ["## The crowd's cost against β", ""]
    if "crowd" in figures:
        lines += ["Mean over seeds, bars the range over seeds.", "", "![crowd cost](crowd_cost.png)", ""]
    else:
        lines += ["Not measured: these eval JSON files have no `crowd_delay`, `human_overlaps` or `reactions` "
                  "(eval writes them from the crowd-cost commit on; re-run the evaluations).", ""]
    lines += [f"- {n}" for n in notes] + ([""] if notes else [])
    lines += ["## Sources", "", "| file | method | world | seed | model sha256 | commit | how the model is known |",
              "|---|---|---|---|---|---|---|"]
    seen = set()
    for r in records:
        if (r.source, r.world) in seen:
            continue
        seen.add((r.source, r.world))
        lines.append(f"| {r.source} | {label(r)} | {r.world} | {r.seed} | `{r.sha}` | {r.commit or '-'} | "
                     f"{r.provenance} |")
    if excluded:
        lines += ["", "Not used:", "", "| file | why |", "|---|---|"] + [f"| {f} | {w} |" for f, w in excluded]
    return "\n".join(lines) + "\n"
