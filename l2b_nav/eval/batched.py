"""Exact evaluation at batch speed: many episodes of one density in lockstep, one forward pass per step.

Each world keeps its own case and its own robot (response tracker and freezing-robot guard,
``Planner.new_robot``); ``Planner.decide_all`` takes for every robot the decision ``Planner.decide`` takes
(the same bits: ``ValueNetwork``'s ``segments``), so every episode is the one ``runner.run_case`` runs, as the
policy node decides it, while the per-call overhead of a decision is shared by the batch. A world that finishes
makes room for the next case.
"""
from __future__ import annotations

import sys

from ..sim.config import EnvConfig
from ..sim.crowd_cost import crowd_delay
from ..sim.scenario import case_rng, circle_crossing
from ..sim.world import World


def batch_size(num_humans: int) -> int:
    """Worlds decided together at density N: about 160 pedestrians in all, 8 to 32 worlds (the fastest per decision
    on one core: a larger pass outgrows the caches)."""
    return max(8, min(32, 160 // max(num_humans, 1)))


def batchable(planner) -> bool:
    """``planner`` is a plain float32 :class:`Planner` around a :class:`ValueNetwork` (what ``decide_all`` decides
    exactly); other decision makers (ORCA, ``learn.handover``, bf16) keep the one-episode runner."""
    planner_module = sys.modules.get("l2b_nav.learn.planner")  # loaded if ``planner`` is one (ORCA needs no torch)
    if planner_module is None or type(planner) is not planner_module.Planner:
        return False
    return not planner.bf16 and type(planner.net) is planner_module.ValueNetwork


def run_batch(planner, env_cfg: EnvConfig, cases: list[int], stream: str = "test",
              crowd_cost: bool = False, size: int | None = None) -> list[World]:
    """``runner.run_case`` of every case of ``cases`` (one density), ``size`` worlds at a time (default
    :func:`batch_size`); the worlds in the order of ``cases``."""
    size = size or batch_size(env_cfg.num_humans)
    pending, active, done = list(reversed(cases)), [], {}
    while True:
        while pending and len(active) < size:
            k = pending.pop()
            world = World(env_cfg, circle_crossing(env_cfg, case_rng(stream, k)), measure_crowd=True)
            active.append((k, world, planner.new_robot()))
        if not active:
            return [done[k] for k in cases]
        decisions = decide_grouped(planner, [w for _, w, _ in active], [r for _, _, r in active])
        for (k, world, _), d in zip(active, decisions):
            world.step(*d.command(env_cfg.kinematics), d.beep)
            if world.done:
                if crowd_cost:
                    world.metrics.crowd_delay = crowd_delay(world)
                done[k] = world
        active = [a for a in active if not a[1].done]


def decide_grouped(planner, worlds: list[World], robots: list[tuple]) -> list:
    """``Planner.decide_all`` of every world on what it observes (``World.observe``); in the order of ``worlds``."""
    seen = [w.observe() for w in worlds]
    return decide_by_count(planner, [w.robot_state() for w in worlds], [h for h, _ in seen], [w.time for w in worlds],
                           robots, [w.robot_omega for w in worlds], [i for _, i in seen])


def decide_by_count(planner, robot_states: list, humans: list, t: list, robots: list[tuple], omega: list,
                    ids: list) -> list:
    """``Planner.decide_all`` of every robot, grouped by the number of pedestrians it sees (decide_all needs one N;
    a sensor makes it differ); ``ids`` per robot (None: row indices); in the order given."""
    groups: dict[int, list[int]] = {}
    for i, h in enumerate(humans):
        groups.setdefault(len(h), []).append(i)
    out = [None] * len(robots)
    for members in groups.values():
        part = [ids[i] for i in members]
        decisions = planner.decide_all([robot_states[i] for i in members], [humans[i] for i in members],
                                       [t[i] for i in members], [robots[i] for i in members],
                                       [omega[i] for i in members], ids=None if all(x is None for x in part) else part)
        for i, d in zip(members, decisions):
            out[i] = d
    return out
