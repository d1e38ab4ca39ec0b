"""``python -m l2b_nav robustness``: one model over a grid of worlds in which a beep may fail.

Every world is the model's own environment with a few parameters changed (``eval --env-set``):
who reacts to beeps at all (``compliance``) and how (``reaction``); what the robot's sensor gives (issue 39:
range, noise, misses, all together) and a crowd that sees the robot. The first four worlds are the
robustness issue's bar; the ``held_out`` ones are in no training mix of this project (the robust
recipe trains in evac with compliance 1.0 / 0.5 / 0.0 and steer with 1.0). Every world runs the
same test cases, so rows compare case by case. One JSON, one table.
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from ..sim.metrics import density_rows, wilson
from .cli import (
    _load_trained,
    _parse_env_set,
    add_decision_guards,
    check_decision_guards,
    decision_guards_of,
    evaluate,
    provenance,
)

PAPER = {"reaction": "evac", "compliance": 1.0}
#: name -> (env overrides, held out of the training mix)
WORLDS: dict[str, tuple[dict, bool]] = {
    "evac_c1.0": ({"reaction": "evac", "compliance": 1.0}, False),  # the paper's world
    "evac_c0.5": ({"reaction": "evac", "compliance": 0.5}, False),
    "steer_c1.0": ({"reaction": "steer", "compliance": 1.0}, False),
    "nobody_c0.0": ({"reaction": "evac", "compliance": 0.0}, False),
    "evac_c0.25": ({"reaction": "evac", "compliance": 0.25}, True),
    "steer_c0.5": ({"reaction": "steer", "compliance": 0.5}, True),
    "gaussian_c1.0": ({"reaction": "gaussian", "compliance": 1.0}, True),
    # what a robot really sees (issue 39, ``sense.sensor``), in the paper's world; a crowd that sees the robot
    "range_4m": ({**PAPER, "sensor_range": 4.0}, True),
    "noise_0.05": ({**PAPER, "position_noise": 0.05}, True),
    "misses_0.1": ({**PAPER, "miss_rate": 0.1}, True),
    "sensing_all": ({**PAPER, "sensor_range": 4.0, "position_noise": 0.05, "miss_rate": 0.1}, True),
    # the control loop as deployed (eval.robot_loop, LATENCY below): a tracker's ~0.1 s, the one-step stress case
    "latency_0.1": (dict(PAPER), True),
    "latency_0.25": (dict(PAPER), True),
    "all_faults": ({**PAPER, "sensor_range": 4.0, "position_noise": 0.05, "miss_rate": 0.1}, True),
    "robot_visible": ({**PAPER, "robot_visible": True}, True),
}
#: worlds run in the policy node's robot loop (``eval --loop robot``), with this observation age [s]; the others
#: are lockstep
LATENCY = {"latency_0.1": 0.1, "latency_0.25": 0.25, "all_faults": 0.25}
BAR_WORLDS = ["evac_c1.0", "evac_c0.5", "steer_c1.0", "nobody_c0.0"]
#: parameters that only matter when the robot beeps (a policy without beeps meets one world in all)
BEEP_ONLY = ("reaction", "compliance", "escape_speed")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--policy", choices=("l2b_sarl", "sarl"), required=True)
    p.add_argument("--beta", type=float, default=None, help="pick the bundled L2B-SARL model of this beta")
    p.add_argument("--model", type=Path, default=None, help="model file (overrides the bundled one)")
    p.add_argument("--worlds", nargs="+", default=list(WORLDS), metavar="NAME",
                   help=f"worlds of the grid (default: all): {', '.join(WORLDS)}; 'bar' = {', '.join(BAR_WORLDS)}")
    p.add_argument("--humans", type=int, nargs="+", default=[5, 10, 15, 20], help="densities N")
    p.add_argument("--cases", type=int, default=500, help="cases per N and world")
    p.add_argument("--first-case", type=int, default=0, help="index K of the first case of the stream")
    p.add_argument("--stream", choices=("test", "val"), default="test",
                   help="case stream: test (reporting) or val (model selection and tuning)")
    p.add_argument("--env-set", nargs="*", default=[], metavar="KEY=VALUE",
                   help="more env changes applied to every world (e.g. escape_speed=1.0)")
    add_decision_guards(p)
    p.add_argument("--site-memory", action="store_true",
                   help="a robot that has worked at the site (eval.site): the model and the bundled beep-trusting "
                        "model behind one handover with a site memory, calibrated on validation episodes of each "
                        "world until the site is trusted or distrusted, then the grid with that verdict")
    p.add_argument("--workers", type=int, default=None, help="processes (default: all cores)")
    p.add_argument("--json", type=Path, default=None, help="write the grid here")


def resolve_worlds(names: list[str]) -> list[str]:
    out = []
    for name in names:
        for n in (BAR_WORLDS if name == "bar" else [name]):
            if n not in WORLDS:
                raise ValueError(f"--worlds {n} is invalid: expected 'bar' or names from {list(WORLDS)}")
            if n not in out:
                out.append(n)
    return out


def world_key(env_set: dict, beeps: bool, latency: float | None = None) -> tuple:
    """What makes two worlds differ for a policy: without beeps, the beep reaction does not matter."""
    key = tuple(sorted((k, v) for k, v in env_set.items() if beeps or k not in BEEP_ONLY))
    return key if latency is None else key + (("latency", latency),)


def main(args: argparse.Namespace) -> int:
    t0 = time.time()
    names = resolve_worlds(args.worlds)
    extra = _parse_env_set(args.env_set)
    if "beep" in extra:
        raise ValueError(f"--env-set beep={extra['beep']} is invalid: a trained model's action set is fixed")
    check_decision_guards(args.stall_window, args.goal_tiebreak)
    if args.policy == "sarl" and args.beta is not None and args.model is None:
        raise ValueError("--beta selects an L2B-SARL model; SARL has no beep and one bundled model")
    from ..learn.planner import bundled_model_path

    model = args.model if args.model else bundled_model_path(args.policy, args.beta,
                                                             extra.get("kinematics", "holonomic"))
    model = model / "model.pt" if Path(model).is_dir() else model
    base = _load_trained(args.policy, args.beta, args.model, extra or None, args.stall_window, args.goal_tiebreak)
    site_settings = check_site_args(args, base)
    if site_settings and any(n in LATENCY for n in names):
        raise ValueError(f"--site-memory runs lockstep only: leave out the robot-loop worlds "
                         f"{[n for n in names if n in LATENCY]} (or pass --worlds without them)")
    beeps = base.env_cfg.beep
    out = {"policy": args.policy, "beta": base.env_cfg.beta if args.policy == "l2b_sarl" else None,
           "model": str(model), **provenance(str(model)), "stream": args.stream, "first_case": args.first_case,
           "cases": args.cases,
           "response_tracking": bool(getattr(base, "response_tracking", False)),
           "compliance_prior": getattr(base, "compliance_prior", None),
           "response_pooling": getattr(base, "response_pooling", None), **decision_guards_of(base),
           **({"site_memory": site_settings} if site_settings else {}), "worlds": {}}
    done: dict[tuple, dict] = {}
    for name in names:
        env_set = {**WORLDS[name][0], **extra}
        latency = LATENCY.get(name)
        key = world_key(env_set, beeps, latency)
        t1 = time.time()
        if site_settings:
            table, note = site_grid(args, model, env_set, site_settings), None
        elif key in done:  # same world for this policy (it never beeps): same episodes
            table = density_rows(done[key])
            note = f"same episodes as {done[key]['name']} (the policy never beeps)"
        else:
            largs = (args.policy, args.beta, args.model, env_set, args.stall_window, args.goal_tiebreak)
            table = evaluate(_load_trained, largs, args.humans, args.cases, args.first_case, args.workers,
                             args.stream, latency=latency)
            note = None
            done[key] = {**table, "name": name}
        out["worlds"][name] = {"env_set": env_set, "held_out": WORLDS[name][1],
                               "loop": "lockstep" if latency is None else "robot",
                               **({} if latency is None else {"latency": latency}), **table,
                               **({"note": note} if note else {}), "wall_time_s": round(time.time() - t1, 1)}
        print(format_grid({"worlds": {name: out["worlds"][name]}}, header=name == names[0]), flush=True)
    out["wall_time_s"] = round(time.time() - t0, 1)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(out, indent=2) + "\n")
        print(f"wrote {args.json}")
    return 0


def check_site_args(args: argparse.Namespace, base) -> dict | None:
    """``--site-memory``'s settings (None without it): the bundled trusting model, the site memory's and the
    calibration's fixed values; a one-line error for a model that cannot hand over."""
    from ..learn.handover import TRUSTING_MODEL, model_file
    from ..learn.site import SITE_TRUST, SITE_WINDOW
    from ..provenance import file_sha256
    from .site import CALIBRATION_CAP, CALIBRATION_FIRST_CASE, check_calibration

    if not args.site_memory:
        return None
    if args.policy != "l2b_sarl" or not getattr(base, "response_tracking", False):
        raise ValueError("--site-memory is invalid with this model: it needs an L2B-SARL model with response "
                         "tracking (e.g. --policy l2b_sarl --beta 0.2)")
    check_calibration(args.stream, args.first_case, args.cases, CALIBRATION_FIRST_CASE, CALIBRATION_CAP)
    trusting = model_file(TRUSTING_MODEL)
    return {"trusting_model": str(trusting), "trusting_model_sha256": file_sha256(trusting), "site_trust": SITE_TRUST,
            "site_window": SITE_WINDOW, "calibration_first_case": CALIBRATION_FIRST_CASE,
            "calibration_cap": CALIBRATION_CAP}


def site_grid(args: argparse.Namespace, model: Path, env_set: dict, settings: dict) -> dict:
    """One world of ``--site-memory``: the calibration (printed), then the grid with the frozen verdict."""
    from ..learn.site import SiteMemory
    from .site import calibrate, site_robot

    site = SiteMemory(settings["site_trust"], settings["site_window"])
    loader_args = (args.policy, args.beta, model, settings["trusting_model"], site, env_set, args.stall_window,
                   args.goal_tiebreak)
    info = calibrate(site_robot(*loader_args), site, args.humans, settings["calibration_first_case"],
                     settings["calibration_cap"])
    print(f"site {info['verdict']} after {info['calibration_episodes']} calibration episodes ({info['responsive']} "
          f"of {info['observed']} observed pedestrians responsive)", flush=True)
    table = evaluate(site_robot, loader_args, args.humans, args.cases, args.first_case, args.workers, args.stream)
    return {**table, "site": info}


def format_grid(grid: dict, header: bool = True) -> str:
    """Text table: world x N with success (95 % CI), collision, timeout, time, beeps and crowd cost."""
    lines = []
    if header:
        lines.append(f"{'world':<14} {'N':>3} {'success (95% CI)':>22} {'coll':>6} {'tout':>6} {'time':>6} "
                     f"{'beep%':>6} {'react':>6} {'overl':>6} {'delay':>6}")
    for name, w in grid["worlds"].items():
        for n in sorted((k for k in w if k.isdigit()), key=int, reverse=True):
            r = w[n]
            lo, hi = r.get("success_ci95") or wilson(r["success"], r["cases"])
            t = f"{r['time']:.2f}" if r["time"] is not None else "-"
            lines.append(f"{name:<14} {n:>3} {r['success']:8.3f} ({lo:.3f}-{hi:.3f}) {r['collision']:6.3f} "
                         f"{r['timeout']:6.3f} {t:>6} {100 * r['beep_frequency']:6.2f} "
                         f"{r.get('reactions', float('nan')):6.2f} {r.get('human_overlaps', float('nan')):6.2f} "
                         f"{r.get('crowd_delay', float('nan')):6.2f}")
    return "\n".join(lines)


# -- the robustness bar and Markdown (``python -m l2b_nav report GRID.json ... [--rank]``) ------------
def is_grid(result: dict) -> bool:
    return isinstance(result.get("worlds"), dict)


def bar_checks(grid: dict, sarl: dict | None) -> dict[str, bool]:
    """The robustness issue's bar for one L2B-SARL grid, against SARL's grid on the same cases:
    paper world: success >= 0.95, collision <= the paper's, timeout <= 0.01, time <= 1.1 x the paper's;
    evac compliance 0.5: success >= 0.95; steer and compliance 0: success >= SARL's - 0.02; the beep
    pays: at N = 15 and 20 in the paper world, time >= 1.5 s below SARL's. Criteria need their worlds."""
    from .reference import PAPER
    from .reference import bar_checks as paper_bar

    worlds = grid["worlds"]
    checks = {}
    if "evac_c1.0" in worlds:
        checks.update({f"{k}@evac_c1.0": ok for k, ok in paper_bar(worlds["evac_c1.0"]).items()})
    for n in PAPER["l2b_sarl"]:
        if n in worlds.get("evac_c0.5", {}):
            checks[f"success@{n}@evac_c0.5"] = worlds["evac_c0.5"][n]["success"] >= 0.95
        if sarl is None:
            continue
        for w in ("steer_c1.0", "nobody_c0.0"):
            if n in worlds.get(w, {}) and n in sarl["worlds"].get(w, {}):
                floor = sarl["worlds"][w][n]["success"] - 0.02
                checks[f"success@{n}@{w}>=sarl-0.02"] = worlds[w][n]["success"] >= floor
        if n in ("15", "20") and n in worlds.get("evac_c1.0", {}) and n in sarl["worlds"].get("evac_c1.0", {}):
            mine, theirs = worlds["evac_c1.0"][n]["time"], sarl["worlds"]["evac_c1.0"][n]["time"]
            checks[f"time@{n}@evac_c1.0<=sarl-1.5"] = mine is not None and theirs is not None and mine <= theirs - 1.5
    return checks


def grid_score(grid: dict) -> float:
    """Mean success over every world and density of a grid (ties of the bar ranking)."""
    rows = [r for w in grid["worlds"].values() for k, r in w.items() if k.isdigit()]
    return sum(r["success"] for r in rows) / max(1, len(rows))


def grid_markdown(grids: list[dict], names: list[str], rank: bool = False) -> str:
    """One table per world (rows: N x file), then the bar of every L2B-SARL grid against the SARL grid."""
    sarl = next((g for g in grids if g.get("policy") == "sarl"), None)
    lines = []
    worlds = [w for w in WORLDS if any(w in g["worlds"] for g in grids)]
    for w in worlds:
        env = next(g["worlds"][w]["env_set"] for g in grids if w in g["worlds"])
        held = " (held out of the training mix)" if WORLDS[w][1] else ""
        lines += [f"**{w}** `{' '.join(f'{k}={v}' for k, v in env.items())}`{held}", "",
                  "| N | model | success (95% CI) | collision | timeout | time (s) | beep % | reactions | "
                  "overlaps | crowd delay (s) |", "|---|---|---|---|---|---|---|---|---|---|"]
        for n in ("20", "15", "10", "5"):
            for g, name in zip(grids, names):
                r = g["worlds"].get(w, {}).get(n)
                if r is None:
                    continue
                lo, hi = r.get("success_ci95") or wilson(r["success"], r["cases"])
                t = f"{r['time']:.2f}" if r["time"] is not None else "-"
                d = r.get("crowd_delay")
                d = "-" if d is None else f"{d:.2f} ({r['crowd_delay_ci95'][0]:.2f}–{r['crowd_delay_ci95'][1]:.2f})"
                lines.append(f"| {n} | {name} | {r['success']:.3f} ({lo:.3f}–{hi:.3f}) | {r['collision']:.3f} | "
                             f"{r['timeout']:.3f} | {t} | {100 * r['beep_frequency']:.1f} | "
                             f"{r.get('reactions', float('nan')):.2f} | {r.get('human_overlaps', float('nan')):.2f} | "
                             f"{d} |")
        lines.append("")
    rows = [(bar_checks(g, sarl), grid_score(g), name) for g, name in zip(grids, names)
            if g.get("policy") == "l2b_sarl"]
    if rank:
        rows.sort(key=lambda x: (list(x[0].values()).count(False), -x[1]))
    if rows:
        lines += ["| model | robustness bar met | mean success | missed |", "|---|---|---|---|"]
        for checks, score, name in rows:
            missed = ", ".join(k for k, ok in checks.items() if not ok) or "-"
            lines.append(f"| {name} | {sum(checks.values())}/{len(checks)} | {score:.3f} | {missed} |")
    return "\n".join(lines) + "\n"
