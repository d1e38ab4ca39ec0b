"""``python -m l2b_nav bench planner``: cost of one lookahead decision, and what ``value_bound`` adds.

The bundled L2B-SARL beta=0.2 planner scores all 17 actions of B worlds with N humans (random
states from the test scenarios: B = 1 is the ROS policy node, B = 32 one batched training
step). For each (B, N) it times ``Planner.scores`` with the value bound off and on, alternating
the two within every run so both see the same machine load; each figure is the median of
``repeats`` runs, and the ratio is on / off. One thread, fp32. The states are episode starts at
t = 12 s, where the clip seldom binds: the bound is computed for every action either way, so its
cost does not depend on whether it binds.

It also times one whole ``Planner.decide`` (B = 1, what the ROS node calls) with the per-pedestrian
response tracking off and on (``learn.response``: observe, estimate, record), alternating likewise,
on the first observation of the robot's episode with the robot moved next to the crowd so that its
beeps reach someone.
"""
from __future__ import annotations

import os
import platform
import statistics
import time

import numpy as np

CASES = ((1, 5), (1, 20), (32, 5), (32, 20))


def _states(planner, batch: int, n: int, seed: int = 0):
    from l2b_nav.learn.planner import pad_humans
    from l2b_nav.sim.scenario import case_rng
    from l2b_nav.sim.world import World

    cfg = planner.env_cfg.replace(num_humans=n)
    worlds = [World(cfg, rng=case_rng("test", seed + i)) for i in range(batch)]
    robot = np.stack([w.robot_state() for w in worlds])
    humans, mask = pad_humans([w.human_states() for w in worlds])
    return robot, humans, mask, np.full(batch, 12.0)


def _per_call_us(fn, calls: int) -> float:
    """Microseconds per call of ``fn()``, averaged over ``calls`` calls."""
    clock = time.perf_counter
    start = clock()
    for _ in range(calls):
        fn()
    return (clock() - start) / calls * 1e6


def _time(planner, args, calls: int) -> float:
    return _per_call_us(lambda: planner.scores(*args), calls)


def _time_bound(planner, args, calls: int) -> float:
    """Microseconds per ``bounded_value`` call on the lookahead of ``args`` (the clip alone)."""
    from l2b_nav.learn.planner import bounded_value
    from l2b_nav.learn.predictor import predict

    robot, humans, mask, t = args
    look = predict(planner.env_cfg, planner.actions, robot, humans, mask, t)
    v = np.zeros(look.reward.shape)
    t_next = t[:, None] + planner.env_cfg.time_step
    return _per_call_us(lambda: bounded_value(v, look.robot, t_next, planner.env_cfg, planner.discount), calls)


def _time_decide(planner, n: int, tracking: bool, calls: int) -> float:
    """Microseconds per ``decide`` of one robot among n humans, response tracking on or off."""
    from l2b_nav.sim.scenario import case_rng
    from l2b_nav.sim.world import World

    world = World(planner.env_cfg.replace(num_humans=n), rng=case_rng("test", 0))
    robot = world.robot_state()
    robot[0:2] = world.human_pos[0] - np.array([0.0, 0.7])  # someone within r_b, ahead
    humans = world.human_states()
    planner.response_tracking = tracking
    planner.reset()
    try:
        return _per_call_us(lambda: planner.decide(robot, humans, 12.0), calls)
    finally:
        planner.response_tracking = True


def run(repeats: int = 5, quick: bool = False) -> dict:
    """Median microseconds per ``scores`` call, bound off and on; prints a table, returns the figures."""
    import torch

    from l2b_nav.learn.planner import load_planner

    if repeats < 1:
        raise ValueError(f"repeats={repeats} is invalid: expected an integer >= 1")
    torch.set_num_threads(1)
    planner = load_planner("l2b_sarl", 0.2)
    calls = 20 if quick else 200
    rows = {}
    for batch, n in CASES:
        args = _states(planner, batch, n)
        off, on = [], []
        for _ in range(repeats):
            planner.value_bound = False
            off.append(_time(planner, args, calls))
            planner.value_bound = True
            on.append(_time(planner, args, calls))
        clip = [_time_bound(planner, args, calls * 10) for _ in range(repeats)]
        rows[f"B{batch}_N{n}"] = {"off_us": statistics.median(off), "on_us": statistics.median(on),
                                  "ratio": statistics.median(b / a for a, b in zip(off, on)),
                                  "clip_only_us": statistics.median(clip)}
    decide = {}
    for n in (5, 20):
        off, on = [], []
        for _ in range(repeats):
            off.append(_time_decide(planner, n, False, calls))
            on.append(_time_decide(planner, n, True, calls))
        decide[f"N{n}"] = {"tracking_off_us": statistics.median(off), "tracking_on_us": statistics.median(on),
                           "ratio": statistics.median(b / a for a, b in zip(off, on))}
    print(f"Planner.scores, 17 actions, {calls} calls per run, median of {repeats} runs (one thread)")
    print("(clip only: the bound and the clip alone, which is all that 'on' adds)")
    print(f"{'case':>8} {'bound off us':>13} {'bound on us':>12} {'on/off':>7} {'clip only us':>13}")
    for key, r in rows.items():
        print(f"{key:>8} {r['off_us']:>13.0f} {r['on_us']:>12.0f} {r['ratio']:>7.3f} {r['clip_only_us']:>13.1f}")
    print(f"Planner.decide (B = 1), response tracking off / on, {calls} calls per run, median of {repeats} runs")
    print(f"{'case':>8} {'tracking off us':>16} {'tracking on us':>15} {'on/off':>7}")
    for key, r in decide.items():
        print(f"{key:>8} {r['tracking_off_us']:>16.0f} {r['tracking_on_us']:>15.0f} {r['ratio']:>7.3f}")
    return {"scores_us": {k: {kk: round(vv, 3) for kk, vv in r.items()} for k, r in rows.items()},
            "decide_us": {k: {kk: round(vv, 3) for kk, vv in r.items()} for k, r in decide.items()},
            "calls_per_run": calls, "repeats": repeats, "quick": quick, "threads": 1,
            "model": "bundled l2b_sarl beta=0.2",
            "machine": {"python": platform.python_version(), "numpy": np.__version__, "torch": torch.__version__,
                        "processor": platform.processor() or platform.machine(), "cpus": os.cpu_count()}}
