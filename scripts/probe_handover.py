"""Probe (docs/results.md §AA, issue 11): can a robot that tells the worlds apart within an episode get the
paper-world model's speed where every beep works, and stay as safe as the robust model where beeps fail?

The robust default (β = 0.2, trained over the four worlds) and a trusting model (``--trusting``, by default
``l2b_sarl_beta0.2_paperworld.pt``, trained where every pedestrian obeys every beep) behind one robot
(``l2b_nav.learn.handover``). Modes:

- ``oracle``: told the world, the trusting model alone in the paper's world (evac, compliance 1) and the robust
  model elsewhere, each as it was trained; the upper bound of any handover.
- ``probe``: ``Handover``: the robust model decides and probes with beeps, hands over to the trusting model once
  ``--answers`` pedestrians were observed, each with a mean response >= ``handover.TRUST``, and back for good once
  a pedestrian's mean observed response is below ``handover.REFUTE``.
- ``optimistic``: the trusting model from the first step, handing back as ``probe`` does.
- ``site``: a robot that has worked at the site (``learn.site.SiteMemory``). First a *calibration*: episodes of
  the validation stream from ``--calibration-first-case`` (the densities in turn) with ``probe``'s handover but no
  probing beeps (``learn.site.site_handover``, what the policy node runs; ``eval.site.calibrate``), each
  episode's observed pedestrians joining the site's memory, until the site is trusted or distrusted (at most
  ``--calibration-cap`` episodes). Then the grid with that verdict kept: a trusted site starts every episode with
  the trusting model as trained (handing back as ``probe`` does), a distrusted one with the robust model alone.
- ``calibrate``: ``site``'s calibration alone, ``--calibrations`` times per world (each from its own validation
  cases, ``--calibration-cap`` apart): how many episodes a site takes to judge, and how often it judges wrongly.
  (``python -m l2b_nav robustness --site-memory`` runs ``site``'s grid as a project command.)
- ``drift``: a site whose crowd changes. ``site``'s calibration in ``--drift-from`` (by default the paper's world,
  where the site is trusted), then ``--drift-episodes`` episodes one after another in each of ``--worlds``, the
  memory still learning (not frozen): how many goals the old verdict survives, and what the robot hits meanwhile.
- ``known_at``: the oracle told the world ``--at`` seconds into each episode instead of before it: the robust
  model until then, from then on the trusting model as trained in the paper's world (no hand-back), the robust
  model throughout elsewhere. How late may a robot learn its world and still win the bulldozer's time?
- ``trust_until``: the other side of it: the trusting model as trained from the first step until ``--at``
  seconds, then the robust model alone, in every world. How long may a robot that knows nothing drive like the
  bulldozer before the crowd it cannot judge yet makes that unsafe?
  Both record per episode when a pedestrian first came within the beep's range r_b of the robot (centre to
  centre, any direction): the earliest moment any beep could have told the robot something.
  (Every mode records it, and how far the robot got towards its goal in the first second, ``progress_1s``.)
- ``evidence``: when the evidence comes. The robust model judges with ``probe``'s probing beeps for the whole
  episode and never hands over; per episode the times at which the 1st to ``EVIDENCE_ANSWERS``-th pedestrian was
  observed (``learn.response``) and their mean responses, so the share of episodes whose first k answers all
  reach ``handover.TRUST`` (a handover after k answers) and when the k-th answer came. As in ``probe``, a response
  below ``handover.REFUTE`` ends the probing for the episode, so the later answers of a refuted episode come from
  the robust model's own beeps; an episode whose first k answers all trust was probed up to its k-th.

After a handover the trusting model plans with the shared tracker's estimates and the step's collision check
that never trusts a pedestrian not yet seen to respond; with ``--unguarded`` it plans as it was trained. Both
run in the deployed setting (the policy node's freezing-robot guard and goal tie-break). The JSON has the layout
of ``robustness --json`` (``report`` reads it and prints the bar), names the robust model by sha256 and the
trusting one beside it, and adds per density how often the robot handed over and back, and when.

Usage: .venv/bin/python scripts/probe_handover.py --mode probe --answers 2 --json OUT.json
"""
from __future__ import annotations

import argparse
import json
import os
import re
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from l2b_nav.eval.cli import provenance  # noqa: E402
from l2b_nav.eval.metrics import summarize  # noqa: E402
from l2b_nav.eval.robustness import BAR_WORLDS, WORLDS  # noqa: E402
from l2b_nav.eval.runner import episode_env, run_case, run_cases  # noqa: E402
from l2b_nav.eval.site import CALIBRATION_CAP, CALIBRATION_FIRST_CASE, check_calibration  # noqa: E402
from l2b_nav.eval.site import calibrate as calibrate_site  # noqa: E402
from l2b_nav.learn.handover import REFUTE, TRUST, Handover  # noqa: E402
from l2b_nav.learn.planner import MODELS_DIR, bundled_model_path, load_planner  # noqa: E402
from l2b_nav.learn.progress import DEPLOYED_TIEBREAK, DEPLOYED_WINDOW  # noqa: E402
from l2b_nav.learn.site import SITE_TRUST, SITE_WINDOW, SiteMemory, check_site  # noqa: E402
from l2b_nav.provenance import file_sha256  # noqa: E402

PAPER_MODEL = MODELS_DIR / "l2b_sarl_beta0.2_paperworld.pt"
MODES = ("oracle", "probe", "optimistic", "site", "calibrate", "drift", "known_at", "trust_until", "evidence")
EVIDENCE_ANSWERS = 4  # evidence: answers recorded per episode
CLOCK_MODES = ("known_at", "trust_until")


class Probe:
    """The decision maker of a mode: a ``Handover`` (probe, optimistic) or, told the world, one of its two
    planners as trained (oracle)."""

    def __init__(self, world_set: dict, mode: str, answers: int, trusting: Path, unguarded: bool,
                 site: SiteMemory | None = None, probe: bool | None = None, at: float | None = None):
        robust = load_planner("l2b_sarl", 0.2, stall_window=DEPLOYED_WINDOW, goal_tiebreak=DEPLOYED_TIEBREAK)
        trust = load_planner("l2b_sarl", None, trusting, stall_window=DEPLOYED_WINDOW,
                             goal_tiebreak=DEPLOYED_TIEBREAK)
        self.env_cfg, self.world_set, self.mode = robust.env_cfg, world_set, mode
        self.paper_world = world_set.get("reaction", "evac") == "evac" and world_set.get("compliance", 1.0) == 1.0
        self.alone = (trust if self.paper_world else robust) if mode == "oracle" else None
        probe = mode == "probe" if probe is None else probe
        clock = mode in CLOCK_MODES  # the state follows the clock: both planners as trained, no probes
        self.at, self.beep_range, self.first_reach, self.answers = at, robust.env_cfg.beep_range, None, []
        self.start = self.progress_1s = None
        if mode == "evidence":  # judging with probes all episode long: no number of answers hands over
            answers, probe = 10 ** 9, True
        self.handover = None if mode == "oracle" else Handover(robust, trust, answers, probe=probe and not clock,
                                                               guarded=not (unguarded or clock), site=site)

    def reset(self) -> None:
        self.first_reach, self.answers, self.start, self.progress_1s = None, [], None, None
        if self.alone is not None:
            self.alone.reset()
            return
        self.handover.reset()
        if self.mode == "optimistic":  # trusting from the first step, until the first ignored beep
            self.handover.state, self.handover.handed_over = "trusting", 0.0

    def decide(self, robot, humans, t: float):
        pos, humans_xy = np.asarray(robot[0:2], dtype=float), np.asarray(humans, dtype=float).reshape(-1, 5)[:, 0:2]
        if self.start is None:  # the start and the unit vector to the goal
            to_goal = np.asarray(robot[5:7], dtype=float) - pos
            self.start = (pos, to_goal / max(1e-9, float(np.linalg.norm(to_goal))))
        elif self.progress_1s is None and t >= 1.0 - 1e-9:
            self.progress_1s = float(np.dot(pos - self.start[0], self.start[1]))
        if self.first_reach is None and len(humans_xy) and \
                np.min(np.linalg.norm(humans_xy - pos, axis=1)) <= self.beep_range:
            self.first_reach = t
        if self.mode == "evidence":
            d = self.handover.decide(robot, humans, t)
            # responses() lists the observed pedestrians in the order they were first observed
            self.answers += [(t, r) for r in self.handover.responses()[len(self.answers):EVIDENCE_ANSWERS]]
            return d
        if self.at is None or self.mode not in CLOCK_MODES:
            return (self.alone or self.handover).decide(robot, humans, t)
        return self._decide_by_clock(np.asarray(robot, dtype=float).reshape(10),
                                     np.asarray(humans, dtype=float).reshape(-1, 5), t)

    def _decide_by_clock(self, robot: np.ndarray, humans: np.ndarray, t: float):
        """``known_at`` / ``trust_until``: the shared tracker and guard see every observation (``observe``), but
        the clock, not the responses, says which planner acts."""
        h, ids = self.handover, np.arange(len(humans))
        h._decided, back = True, h.handed_back
        h.observe(robot, humans, t, ids)
        h.handed_back = back  # a refuting response does not hand back here: the clock decides
        if self.mode == "known_at":
            trusting = self.paper_world and t >= self.at
        else:
            trusting = t < self.at
        if trusting and h.handed_over is None:
            h.handed_over = t
        if not trusting and h.handed_over is not None and h.handed_back is None:
            h.handed_back = t
        h.state = "trusting" if trusting else "robust"
        return h.act(robot, humans, t, ids)

    def episode_extra(self) -> dict:
        """When the episode just run handed over and back (s; None where it did not): ``eval.runner.run_cases``
        adds it to the episode's record."""
        seen = {"first_reach": self.first_reach, "progress_1s": self.progress_1s}
        if self.mode == "evidence":
            return {"handed_over": None, "handed_back": None, **seen,
                    "answers": [[t, round(r, 4)] for t, r in self.answers]}
        if self.alone is not None:
            return {"handed_over": 0.0 if self.paper_world else None, "handed_back": None, **seen}
        return {"handed_over": self.handover.handed_over, "handed_back": self.handover.handed_back, **seen}


def evidence_stats(episodes: list[dict]) -> dict:
    """``evidence``: per k, the share of episodes with k answers, with k answers all >= TRUST (a handover after k
    answers), and the median and quartiles of the k-th answer's time."""
    out = {}
    for k in range(1, EVIDENCE_ANSWERS + 1):
        times = [e["answers"][k - 1][0] for e in episodes if len(e["answers"]) >= k]
        trusting = [e for e in episodes if len(e["answers"]) >= k and all(r >= TRUST for _, r in e["answers"][:k])]
        out[str(k)] = {"answered": len(times) / len(episodes), "all_trusted": len(trusting) / len(episodes),
                       "time_median": float(np.median(times)) if times else None,
                       "time_quartiles": [float(q) for q in np.percentile(times, [25, 75])] if times else None}
    return {"answers": out}


def handover_stats(episodes: list[dict]) -> dict:
    over = [e["handed_over"] for e in episodes if e["handed_over"] is not None]
    back = [e for e in episodes if e["handed_back"] is not None]
    reach = [e["first_reach"] for e in episodes if e.get("first_reach") is not None]
    ahead = [e["progress_1s"] for e in episodes if e.get("progress_1s") is not None]
    return {"handed_over": len(over) / len(episodes), "handover_time": float(np.mean(over)) if over else None,
            "handed_back": len(back) / len(episodes), "reached": len(reach) / len(episodes),
            "first_reach_median": float(np.median(reach)) if reach else None,
            "first_reach_quartiles": [float(q) for q in np.percentile(reach, [25, 75])] if reach else None,
            "progress_1s_mean": float(np.mean(ahead)) if ahead else None}


def world(name: str) -> str:
    """A world of ``eval.robustness.WORLDS``, or one named ``<reaction>_c<compliance>`` (held out)."""
    if name not in WORLDS:
        m = re.fullmatch(r"(evac|steer|gaussian)_c(0(\.\d+)?|1(\.0+)?)", name)
        if m is None:
            raise argparse.ArgumentTypeError(f"world {name!r} is invalid: expected one of {', '.join(WORLDS)} or "
                                             "<evac|steer|gaussian>_c<compliance in [0, 1]>, e.g. evac_c0.9")
        WORLDS[name] = ({"reaction": m.group(1), "compliance": float(m.group(2))}, True)
    return name


def calibrate(world_set: dict, a: argparse.Namespace, first_case: int | None = None) -> tuple[SiteMemory, dict]:
    """The site's memory after the calibration episodes (``eval.site.calibrate``, frozen), and what they cost."""
    first_case = a.calibration_first_case if first_case is None else first_case
    site = SiteMemory(a.site_trust, a.site_window)
    robot = Probe(world_set, "site", a.answers, a.trusting, a.unguarded, site, a.site_probe)
    return site, calibrate_site(robot, site, a.humans, first_case, a.calibration_cap)


def _calibration(job: tuple) -> dict:
    world_set, a, first_case = job
    return calibrate(world_set, a, first_case)[1]


def calibrations(world_set: dict, a: argparse.Namespace) -> dict:
    """``--calibrations`` independent calibrations of one world, and what they say together."""
    from concurrent.futures import ProcessPoolExecutor

    jobs = [(world_set, a, a.calibration_first_case + k * a.calibration_cap) for k in range(a.calibrations)]
    with ProcessPoolExecutor(a.workers) as ex:
        runs = list(ex.map(_calibration, jobs))
    verdicts = [r["verdict"] for r in runs]
    return {"calibrations": runs, **{v: verdicts.count(v) for v in ("trusted", "distrusted", "unknown")},
            "episodes_median": float(np.median([r["calibration_episodes"] for r in runs])),
            "episodes_max": max(r["calibration_episodes"] for r in runs),
            "calibration_episodes": sum(r["calibration_episodes"] for r in runs),
            **{f"calibration_{o}": sum(r[f"calibration_{o}"] for r in runs) for o in ("success", "collision",
                                                                                       "timeout")},
            "calibration_beep_frequency": sum(r["calibration_beeps"] for r in runs) / max(
                1, sum(r["calibration_steps"] for r in runs)),
            "calibration_human_overlaps": sum(r["calibration_human_overlaps"] for r in runs) / max(
                1, sum(r["calibration_episodes"] for r in runs))}  # per episode


def _drift(job: tuple) -> dict:
    """One world's episodes after the change, in order (the site's memory learns from each)."""
    import copy

    import torch

    name, site, a = job
    torch.set_num_threads(1)
    site = copy.deepcopy(site)
    robot = Probe(WORLDS[name][0], "site", a.answers, a.trusting, a.unguarded, site, a.site_probe)
    eps = []
    for k in range(a.drift_episodes):
        n = a.humans[k % len(a.humans)]
        world = run_case(robot, episode_env(robot, n), a.first_case + k, a.stream)  # reset: the last one joins
        m = world.metrics
        eps.append({"num_humans": n, "case": a.first_case + k, "verdict": robot.handover.verdict,
                    "outcome": m.outcome, "steps": m.steps, "beeps": m.beeps, "human_overlaps": m.human_overlaps,
                    **robot.episode_extra()})
    verdicts = [e["verdict"] for e in eps]

    def first(pred):
        return next((i for i, v in enumerate(verdicts) if pred(v)), None)

    trusted = [e for e in eps if e["verdict"] == "trusted"]
    by_verdict = {v: [e for e in eps if e["verdict"] == v] for v in ("trusted", "unknown", "distrusted")}
    cost = {v: {"episodes": len(es),
                "beep_frequency": sum(e["beeps"] for e in es) / max(1, sum(e["steps"] for e in es)),
                "human_overlaps": float(np.mean([e["human_overlaps"] for e in es])) if es else None}
            for v, es in by_verdict.items()}  # over the densities the verdict's episodes had
    return {"env_set": WORLDS[name][0], "held_out": WORLDS[name][1], "episodes": eps,
            "first_not_trusted": first(lambda v: v != "trusted"),
            "first_distrusted": first(lambda v: v == "distrusted"),
            "final_verdict": site.verdict(), "final_site": site.summary(),
            "trusted_episodes": len(trusted), "by_verdict": cost,
            "trusted_collisions": sum(e["outcome"] == "collision" for e in trusted),
            **{o: sum(e["outcome"] == o for e in eps) for o in ("success", "collision", "timeout")}}


def drift(a: argparse.Namespace) -> dict:
    """``--mode drift``: the calibrated site's memory carried into each world of ``--worlds``."""
    from concurrent.futures import ProcessPoolExecutor

    site, calibration = calibrate(WORLDS[a.drift_from][0], a)
    site.frozen = False
    with ProcessPoolExecutor(a.workers) as ex:
        runs = list(ex.map(_drift, [(name, site, a) for name in a.worlds]))
    return {"drift_from": a.drift_from, "calibration": calibration, "stream": a.stream, "first_case": a.first_case,
            "drift_episodes": a.drift_episodes, "worlds": dict(zip(a.worlds, runs))}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--mode", choices=MODES, required=True)
    p.add_argument("--answers", type=int, default=2, help="probe: pedestrians seen to respond before the handover")
    p.add_argument("--trusting", type=Path, default=PAPER_MODEL, help="the trusting model (default: %(default)s)")
    p.add_argument("--unguarded", action="store_true",
                   help="after a handover the paper-world model plans as trained (every beep obeyed, no check)")
    p.add_argument("--worlds", nargs="+", default=BAR_WORLDS, type=world,
                   help="worlds of eval.robustness, or REACTION_cCOMPLIANCE (e.g. evac_c0.9); default: the bar's")
    p.add_argument("--humans", type=int, nargs="+", default=[5, 10, 15, 20])
    p.add_argument("--stream", default="val", choices=["val", "test"])
    p.add_argument("--first-case", type=int, default=2000)
    p.add_argument("--cases", type=int, default=200)
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    p.add_argument("--site-trust", type=float, default=SITE_TRUST, help="site: learn.site trust (%(default)s)")
    p.add_argument("--site-window", type=int, default=SITE_WINDOW, help="site: pedestrians remembered")
    p.add_argument("--calibration-first-case", type=int, default=CALIBRATION_FIRST_CASE,
                   help="site: first validation case of the calibration (not in the grid's cases)")
    p.add_argument("--calibration-cap", type=int, default=CALIBRATION_CAP, help="site: most calibration episodes")
    p.add_argument("--calibrations", type=int, default=10, help="calibrate: calibrations per world")
    p.add_argument("--site-probe", action="store_true",
                   help="site, calibrate, drift (ablation): an unknown site's handover also probes with beeps, as "
                        "--mode probe does (the policy node's site memory does not)")
    p.add_argument("--drift-from", type=world, default="evac_c1.0", help="drift: the world calibrated in")
    p.add_argument("--drift-episodes", type=int, default=100, help="drift: episodes per world after the change")
    p.add_argument("--at", type=float, default=None,
                   help="known_at / trust_until: seconds into each episode at which the planner changes")
    p.add_argument("--json", type=Path, required=True)
    a = p.parse_args()
    if a.answers < 1:
        p.error(f"--answers {a.answers} is invalid: expected an integer >= 1")
    if (a.mode in CLOCK_MODES) != (a.at is not None) or (a.at is not None and not a.at >= 0):
        p.error(f"--at {a.at} is invalid with --mode {a.mode}: expected seconds >= 0 with known_at or "
                "trust_until, and no --at otherwise")
    try:
        check_site(a.site_trust, a.site_window)
        check_calibration(a.stream if a.mode == "site" else "test", a.first_case, a.cases, a.calibration_first_case,
                          a.calibration_cap)
    except ValueError as exc:
        p.error(str(exc))
    t0 = time.time()
    robust = bundled_model_path("l2b_sarl", 0.2)
    result = {"policy": "l2b_sarl", "beta": 0.2, "model": str(robust), **provenance(str(robust)),
              "handover_model": str(a.trusting), "handover_model_sha256": file_sha256(a.trusting),
              "probe": "scripts/probe_handover.py", "mode": a.mode, "answers": a.answers, "trust": TRUST,
              "refute": REFUTE, "unguarded": a.unguarded, "stall_window": DEPLOYED_WINDOW,
              "goal_tiebreak": DEPLOYED_TIEBREAK, "site_probe": a.site_probe, "at": a.at}
    if a.mode == "drift":
        result.update(site_trust=a.site_trust, site_window=a.site_window, **drift(a))
        for name, w in result["worlds"].items():
            print(name, {k: w[k] for k in ("first_not_trusted", "first_distrusted", "final_verdict",
                                           "trusted_episodes", "trusted_collisions", "success", "collision",
                                           "timeout")}, flush=True)
        return write(result, a.json, t0)
    if a.mode == "calibrate":
        result.update(site_trust=a.site_trust, site_window=a.site_window, calibration_cap=a.calibration_cap,
                      worlds={})
        for name in a.worlds:
            result["worlds"][name] = {"env_set": WORLDS[name][0], "held_out": WORLDS[name][1],
                                      **calibrations(WORLDS[name][0], a)}
            w = result["worlds"][name]
            print(name, {k: w[k] for k in ("trusted", "distrusted", "unknown", "episodes_median", "episodes_max")},
                  flush=True)
        return write(result, a.json, t0)
    cases = list(range(a.first_case, a.first_case + a.cases))
    eps, sites = {}, {}
    for name in a.worlds:
        site = None
        if a.mode == "site":
            site, sites[name] = calibrate(WORLDS[name][0], a)
            print(name, "site", sites[name], flush=True)
        # the site's grid probes as its calibration did (an unknown verdict); other modes: probe's own default
        eps[name] = run_cases(Probe, (WORLDS[name][0], a.mode, a.answers, a.trusting, a.unguarded, site,
                                      a.site_probe or None, a.at), a.humans, cases, a.stream, a.workers)
    result.update(stream=a.stream, first_case=a.first_case, cases=a.cases, worlds={})
    for name in a.worlds:
        table = {}
        for n in a.humans:
            rows = eps[name][n]
            table[str(n)] = {**summarize(rows), **handover_stats(rows),
                             **(evidence_stats(rows) if a.mode == "evidence" else {})}
        result["worlds"][name] = {"env_set": WORLDS[name][0], "held_out": WORLDS[name][1], **table,
                                  **({"site": sites[name]} if name in sites else {})}
        print(name, {n: (round(r["success"], 3), None if r["time"] is None else round(r["time"], 2),
                         round(r["handed_over"], 2), round(r["handed_back"], 2)) for n, r in table.items()}, flush=True)
    return write(result, a.json, t0)


def write(result: dict, path: Path, t0: float) -> int:
    result["wall_time_s"] = round(time.time() - t0, 1)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {path} ({result['wall_time_s']} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
