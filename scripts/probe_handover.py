"""Probe (docs/results.md §AA, issue 11): can a robot that tells the worlds apart within an episode get the
paper-world model's speed where every beep works, and stay as safe as the robust model where beeps fail?

Two bundled models share one response tracker (``learn.response``): the robust default (β = 0.2, trained over
the four worlds) and the paper-world model (``l2b_sarl_beta0.2_paperworld.pt``, trained where every pedestrian
obeys every beep). Modes:

- ``oracle``: told the world, the paper-world model in the paper's world (evac, compliance 1) and the robust
  model elsewhere; the upper bound of any handover.
- ``probe``: the robust model decides, and while the crowd is not judged, a step it would take silently is
  taken beeping when the beep reaches a pedestrian not yet seen to respond (a probe). Once ``--answers``
  observed responses are all >= ``--trust`` it hands over to the paper-world model; one response below
  ``--refute`` hands back to the robust model for good.
- ``optimistic``: the paper-world model from the first step, handing back to the robust model at the first
  response below ``--refute``.

After a handover the paper-world model plans with the shared tracker's estimates and the step's collision
check that never trusts a pedestrian not yet seen to respond (``predictor.predict``); with ``--unguarded`` it
plans as it was trained (every beep obeyed at once, no such check). Both models run in the
deployed setting (``--stall-window 2 --goal-tiebreak 0.01``). The JSON has the layout of ``robustness --json``
(so ``report`` reads it and prints the bar), names the robust model by sha256 and the paper-world model
beside it, and adds per density how often the robot handed over and back, and when.

Usage: .venv/bin/python scripts/probe_handover.py --mode probe --answers 2 --json OUT.json
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from l2b_nav.eval.cli import provenance  # noqa: E402
from l2b_nav.eval.metrics import episode_dict, summarize  # noqa: E402
from l2b_nav.eval.robustness import BAR_WORLDS, WORLDS  # noqa: E402
from l2b_nav.eval.runner import episode_env, run_case  # noqa: E402
from l2b_nav.learn.planner import Decision, bundled_model_path, load_planner  # noqa: E402
from l2b_nav.learn.response import default_ids  # noqa: E402
from l2b_nav.provenance import file_sha256  # noqa: E402
from l2b_nav.sim import beep as beep_model  # noqa: E402

PAPER_MODEL = bundled_model_path("l2b_sarl", 0.2).with_name("l2b_sarl_beta0.2_paperworld.pt")
MODES = ("oracle", "probe", "optimistic")


class Handover:
    """The robust planner and the paper-world planner behind one ``decide``, switched on observed responses."""

    def __init__(self, world_set: dict, mode: str, answers: int, trust: float, refute: float,
                 unguarded: bool = False):
        self.robust = load_planner("l2b_sarl", 0.2, stall_window=2.0, goal_tiebreak=0.01)
        self.paper = load_planner("l2b_sarl", 0.2, model_path=PAPER_MODEL, stall_window=2.0, goal_tiebreak=0.01)
        # one tracker and one freezing-robot guard for both: the evidence and the progress are the robot's
        self.paper.response_tracking = not unguarded  # unguarded: it plans as trained, trusting every beep
        self.paper._tracker, self.paper._guard = self.robust._tracker, self.robust._guard
        self.tracker, self.guard = self.robust._tracker, self.robust._guard
        self.env_cfg, self.world_set = self.robust.env_cfg, world_set
        self.mode, self.answers, self.trust, self.refute = mode, answers, trust, refute
        paper_world = world_set.get("reaction", "evac") == "evac" and world_set.get("compliance", 1.0) == 1.0
        self.oracle_paper = mode == "oracle" and paper_world

    def reset(self) -> None:
        self.robust.reset()
        if self.oracle_paper:
            self.paper_alone.reset()
        self.state = "paper" if self.mode == "optimistic" or self.oracle_paper else "judging"
        self.handed_over = 0.0 if self.state == "paper" else None
        self.handed_back = None

    def _responses(self) -> list[float]:
        return [self.tracker._sum[i] / self.tracker._n[i] for i in self.tracker._n]

    def decide(self, robot, humans, t: float) -> Decision:
        robot, humans = np.asarray(robot, float), np.asarray(humans, float).reshape(-1, 5)
        if self.mode == "oracle":
            return (self.paper_alone if self.oracle_paper else self.robust).decide(robot, humans, t)
        ids = default_ids(humans, None)
        self.tracker.observe(humans, ids)
        self.guard.observe(t, math.hypot(robot[5] - robot[0], robot[6] - robot[1]))
        seen = self._responses()
        if self.state != "robust" and any(r < self.refute for r in seen):
            self.state, self.handed_back = "robust", t
        elif self.state == "judging" and len(seen) >= self.answers and min(seen) >= self.trust:
            self.state, self.handed_over = "paper", t
        planner = self.paper if self.state == "paper" else self.robust
        d = planner.decide(robot, humans, t, observe=False, record=False)
        if self.mode == "probe" and self.state == "judging" and not d.beep and len(humans):
            d = self._probe(d, robot, humans, ids)
        self.tracker.record(robot, humans, ids, d.vx, d.vy, d.beep)
        return d

    def _probe(self, d: Decision, robot, humans, ids) -> Decision:
        """The same velocity with a beep, when that beep reaches a pedestrian not yet seen to respond."""
        same = np.flatnonzero(np.isclose(self.robust.actions[:, 0], d.vx) & np.isclose(self.robust.actions[:, 1], d.vy)
                              & (self.robust.actions[:, 2] > 0.5))
        if not len(same):  # standing still: no beeping action
            return d
        _, verified = self.tracker.gains(ids)
        front = beep_model.front_direction(np.array([d.vx, d.vy]), robot[5:7] - robot[0:2])
        reached, _, _ = beep_model.affected(humans[:, 0:2], robot[0:2], front, self.env_cfg.beep_range,
                                            self.env_cfg.beep_zone)
        return Decision(d.vx, d.vy, True, int(same[0])) if (reached & ~verified).any() else d

    @property
    def paper_alone(self):
        """The oracle's paper-world model as it was trained: no tracker, its own lookahead."""
        if not hasattr(self, "_paper_alone"):
            self._paper_alone = load_planner("l2b_sarl", 0.2, model_path=PAPER_MODEL, stall_window=2.0,
                                             goal_tiebreak=0.01)
        return self._paper_alone


_WORKER: dict = {}


def _init(args_dict):
    import torch

    torch.set_num_threads(1)
    _WORKER["args"] = args_dict


def _chunk(job):
    name, n, cases, stream = job
    a = _WORKER["args"]
    planner = Handover(WORLDS[name][0], a["mode"], a["answers"], a["trust"], a["refute"], a["unguarded"])
    cfg = episode_env(planner, n)
    out = []
    for k in cases:
        world = run_case(planner, cfg, k, stream, crowd_cost=True)
        out.append({**episode_dict(k, world.metrics), "handed_over": planner.handed_over,
                    "handed_back": planner.handed_back})
    return name, n, out


def handover_stats(episodes: list[dict]) -> dict:
    over = [e["handed_over"] for e in episodes if e["handed_over"] is not None]
    back = [e for e in episodes if e["handed_back"] is not None]
    return {"handed_over": len(over) / len(episodes), "handover_time": float(np.mean(over)) if over else None,
            "handed_back": len(back) / len(episodes)}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--mode", choices=MODES, required=True)
    p.add_argument("--answers", type=int, default=2, help="probe: responses seen before the handover")
    p.add_argument("--trust", type=float, default=0.8, help="probe: every seen response at least this")
    p.add_argument("--refute", type=float, default=0.5, help="a response below this hands back for good")
    p.add_argument("--unguarded", action="store_true",
                   help="after a handover the paper-world model plans as trained (every beep obeyed, no check)")
    p.add_argument("--worlds", nargs="+", default=BAR_WORLDS, choices=sorted(WORLDS))
    p.add_argument("--humans", type=int, nargs="+", default=[5, 10, 15, 20])
    p.add_argument("--stream", default="val", choices=["val", "test"])
    p.add_argument("--first-case", type=int, default=2000)
    p.add_argument("--cases", type=int, default=200)
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    p.add_argument("--json", type=Path, required=True)
    a = p.parse_args()
    if a.answers < 0 or not 0.0 <= a.refute <= a.trust <= 1.0:
        p.error(f"--answers {a.answers} --refute {a.refute} --trust {a.trust}: expected answers >= 0 and "
                "0 <= refute <= trust <= 1")
    t0 = time.time()
    cases = list(range(a.first_case, a.first_case + a.cases))
    chunk = max(1, len(cases) // (2 * a.workers))
    jobs = [(w, n, cases[i:i + chunk], a.stream)
            for w in a.worlds for n in a.humans for i in range(0, len(cases), chunk)]
    eps: dict = {}
    with ProcessPoolExecutor(a.workers, initializer=_init, initargs=(vars(a) | {"json": None},)) as ex:
        for name, n, out in ex.map(_chunk, jobs):
            eps.setdefault(name, {}).setdefault(n, []).extend(out)
    robust = bundled_model_path("l2b_sarl", 0.2)
    result = {"policy": "l2b_sarl", "beta": 0.2, "model": str(robust), **provenance(str(robust)),
              "handover_model": str(PAPER_MODEL), "handover_model_sha256": file_sha256(PAPER_MODEL),
              "probe": "scripts/probe_handover.py", "mode": a.mode, "answers": a.answers, "trust": a.trust,
              "refute": a.refute, "unguarded": a.unguarded, "stream": a.stream, "first_case": a.first_case,
              "cases": a.cases,
              "stall_window": 2.0, "goal_tiebreak": 0.01, "worlds": {}}
    for name in a.worlds:
        table = {}
        for n in a.humans:
            rows = sorted(eps[name][n], key=lambda e: e["case"])
            table[str(n)] = {**summarize(rows), **handover_stats(rows)}
        result["worlds"][name] = {"env_set": WORLDS[name][0], "held_out": WORLDS[name][1], **table}
        print(name, {n: (round(r["success"], 3), None if r["time"] is None else round(r["time"], 2),
                         round(r["handed_over"], 2), round(r["handed_back"], 2)) for n, r in table.items()}, flush=True)
    result["wall_time_s"] = round(time.time() - t0, 1)
    a.json.parent.mkdir(parents=True, exist_ok=True)
    a.json.write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {a.json} ({result['wall_time_s']} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
