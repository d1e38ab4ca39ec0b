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

Last, it times ``decide`` along the planner's own episodes (N = 20, test cases 0..), once back to back
and once with the process idle for one control period (the model's time step, 0.25 s) before every
decision, as the ROS policy node decides at a fixed rate and sleeps in between. The two modes alternate
run by run; each reports p50 and p99 per decision, medians over the runs. The difference is what an idle
CPU costs a decision (cold caches, a halted virtual CPU waking up), not planner code.

And it times ``decide`` along the same episodes back to back with ``beep_outcomes`` off and on (the lookahead
that scores a beep reaching unverified pedestrians by both outcomes, ``Planner._outcome_states``), the two
alternating run by run on the same states, whatever the model was trained with: the ratio is what scoring both
outcomes costs the ROS node per decision. ``--model FILE`` measures another L2B-SARL model than the bundled one.

Last, the policy node's ``site_memory`` (``learn.site``): ``decide`` along the same states by the model alone and
by the ``learn.site.site_handover`` of the model and the beep-trusting paper-world model whose (frozen) site
memory is unknown (the model decides and may hand over), trusted (the trusting model from the first step) or
distrusted (the model alone behind the handover). The four alternate run by run; the ratios are p50 against the
model alone.
"""
from __future__ import annotations

import os
import platform
import statistics
import time
from pathlib import Path

import numpy as np

CASES = ((1, 5), (1, 20), (32, 5), (32, 20))
IDLE_HUMANS = 20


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


def _episode_states(planner, n: int, decisions: int, stream: str = "test") -> list[tuple]:
    """(robot, humans, t) of the first ``decisions`` steps of the planner's own episodes on cases 0, 1, ..."""
    from l2b_nav.eval.runner import episode_env
    from l2b_nav.sim.scenario import case_rng, circle_crossing
    from l2b_nav.sim.world import World

    cfg = episode_env(planner, n)
    states, case = [], 0
    while len(states) < decisions:
        world = World(cfg, circle_crossing(cfg, case_rng(stream, case)))
        planner.reset()
        while not world.done and len(states) < decisions:
            robot, humans = world.robot_state(), world.human_states()
            states.append((robot, humans, world.time))
            d = planner.decide(robot, humans, world.time)
            world.step(d.vx, d.vy, d.beep)
        case += 1
    return states


def _decide_latencies_ms(planner, states: list[tuple], idle_s: float) -> list[float]:
    """Milliseconds per ``decide`` over ``states`` (one episode stream), each after ``idle_s`` asleep."""
    clock, out = time.perf_counter, []
    planner.reset()
    for robot, humans, t in states:
        if idle_s > 0.0:
            time.sleep(idle_s)
        start = clock()
        planner.decide(robot, humans, t)
        out.append((clock() - start) * 1e3)
    return out


def _p50_p99(lat: list[float]) -> dict:
    p50, p99 = np.percentile(lat, [50, 99])
    return {"p50_ms": float(p50), "p99_ms": float(p99), "max_ms": max(lat)}


def _medians(runs: dict) -> dict:
    return {mode: {k: statistics.median(r[k] for r in rs) for k in ("p50_ms", "p99_ms", "max_ms")}
            for mode, rs in runs.items()}


def run_idle(planner, repeats: int, states: list[tuple]) -> dict:
    """``decide`` back to back against after one control period idle: p50 / p99 ms, medians over runs."""
    idle_s = planner.env_cfg.time_step
    runs = {"back_to_back": [], "after_idle": []}
    for _ in range(repeats):
        for mode, gap in (("back_to_back", 0.0), ("after_idle", idle_s)):
            runs[mode].append(_p50_p99(_decide_latencies_ms(planner, states, gap)))
    out = _medians(runs)
    out["after_idle"]["idle_s"] = idle_s
    out["p50_ratio"] = out["after_idle"]["p50_ms"] / out["back_to_back"]["p50_ms"]
    out.update(humans=IDLE_HUMANS, decisions_per_run=len(states), runs=runs)
    return out


def run_outcomes(planner, repeats: int, states: list[tuple]) -> dict:
    """``decide`` back to back on ``states`` with ``beep_outcomes`` off and on in turn: p50 / p99 ms, medians over
    runs, and the ratio of the p50s (on / off). The planner's own setting is restored afterwards."""
    own = planner.beep_outcomes
    runs = {"off": [], "on": []}
    try:
        for i in range(repeats):
            for mode in (("off", "on") if i % 2 == 0 else ("on", "off")):
                planner.beep_outcomes = mode == "on"
                runs[mode].append(_p50_p99(_decide_latencies_ms(planner, states, 0.0)))
    finally:
        planner.beep_outcomes = own
    out = _medians(runs)
    out["p50_ratio"] = statistics.median(b["p50_ms"] / a["p50_ms"] for a, b in zip(runs["off"], runs["on"]))
    out.update(model_setting=own, humans=IDLE_HUMANS, decisions_per_run=len(states), runs=runs)
    return out


SITE_MODES = ("alone", "unknown", "trusted", "distrusted")


def run_site(path: Path, repeats: int, states: list[tuple]) -> dict:
    """``decide`` back to back on ``states`` by the model alone and behind a site-memory ``Handover`` in each
    verdict (module docstring): p50 / p99 ms, medians over runs, and each p50 against the model alone's."""
    from l2b_nav.eval.site import site_robot
    from l2b_nav.learn.handover import TRUSTING_MODEL
    from l2b_nav.learn.planner import load_planner
    from l2b_nav.learn.site import SiteMemory

    robots = {"alone": load_planner("l2b_sarl", model_path=path)}
    for verdict, seen in (("unknown", []), ("trusted", [1.0] * 100), ("distrusted", [0.0] * 10)):
        site = SiteMemory()
        site.remember(seen)
        site.frozen = True  # each run's reset leaves the verdict as it is
        robots[verdict] = site_robot("l2b_sarl", None, path, TRUSTING_MODEL, site)
        assert robots[verdict].verdict == verdict
    runs = {mode: [] for mode in SITE_MODES}
    for i in range(repeats):
        for mode in SITE_MODES[i % len(SITE_MODES):] + SITE_MODES[:i % len(SITE_MODES)]:
            runs[mode].append(_p50_p99(_decide_latencies_ms(robots[mode], states, 0.0)))
    out = _medians(runs)
    for mode in SITE_MODES[1:]:
        out[mode]["p50_ratio"] = statistics.median(b["p50_ms"] / a["p50_ms"]
                                                   for a, b in zip(runs["alone"], runs[mode]))
    out.update(humans=IDLE_HUMANS, decisions_per_run=len(states), trusting_model=TRUSTING_MODEL, runs=runs)
    return out


def run(repeats: int = 5, quick: bool = False, model=None) -> dict:
    """Median microseconds per ``scores`` call, bound off and on; prints a table, returns the figures."""
    import torch

    from l2b_nav.learn.planner import bundled_model_path, load_planner
    from l2b_nav.provenance import file_sha256, git_commit

    if repeats < 1:
        raise ValueError(f"repeats={repeats} is invalid: expected an integer >= 1")
    torch.set_num_threads(1)
    path = bundled_model_path("l2b_sarl", 0.2) if model is None else Path(model)
    what = "bundled l2b_sarl beta=0.2" if model is None else f"model file {model}"
    planner = load_planner("l2b_sarl", model_path=path)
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
    states = _episode_states(planner, IDLE_HUMANS, 12 if quick else 80)
    idle = run_idle(planner, repeats, states)
    outcomes = run_outcomes(planner, repeats, states)
    site = run_site(path, repeats, states)
    print(f"Planner.scores, 17 actions, {calls} calls per run, median of {repeats} runs (one thread)")
    print("(clip only: the bound and the clip alone, which is all that 'on' adds)")
    print(f"{'case':>8} {'bound off us':>13} {'bound on us':>12} {'on/off':>7} {'clip only us':>13}")
    for key, r in rows.items():
        print(f"{key:>8} {r['off_us']:>13.0f} {r['on_us']:>12.0f} {r['ratio']:>7.3f} {r['clip_only_us']:>13.1f}")
    print(f"Planner.decide (B = 1), response tracking off / on, {calls} calls per run, median of {repeats} runs")
    print(f"{'case':>8} {'tracking off us':>16} {'tracking on us':>15} {'on/off':>7}")
    for key, r in decide.items():
        print(f"{key:>8} {r['tracking_off_us']:>16.0f} {r['tracking_on_us']:>15.0f} {r['ratio']:>7.3f}")
    print(f"Planner.decide along its own episodes (N = {IDLE_HUMANS}, {idle['decisions_per_run']} decisions per run), "
          f"median of {repeats} runs")
    print(f"{'mode':>24} {'p50 ms':>7} {'p99 ms':>7} {'max ms':>7}")
    idle_label = f"after {idle['after_idle']['idle_s']:g} s idle"
    for mode, label in (("back_to_back", "back to back"), ("after_idle", idle_label)):
        r = idle[mode]
        print(f"{label:>24} {r['p50_ms']:>7.2f} {r['p99_ms']:>7.2f} {r['max_ms']:>7.2f}")
    print(f"Planner.decide along the same episodes, beep_outcomes off / on (the model's own: "
          f"{'on' if outcomes['model_setting'] else 'off'}), median of {repeats} runs; p50 on/off "
          f"{outcomes['p50_ratio']:.3f}")
    for mode in ("off", "on"):
        r = outcomes[mode]
        print(f"{'beep_outcomes ' + mode:>24} {r['p50_ms']:>7.2f} {r['p99_ms']:>7.2f} {r['max_ms']:>7.2f}")
    print(f"decide along the same episodes: the model alone, and behind a site_memory Handover by the site's verdict, "
          f"median of {repeats} runs")
    print(f"{'mode':>24} {'p50 ms':>7} {'p99 ms':>7} {'max ms':>7} {'p50 / alone':>12}")
    for mode in SITE_MODES:
        r = site[mode]
        ratio = f"{r['p50_ratio']:>12.3f}" if "p50_ratio" in r else f"{'':>12}"
        print(f"{'site ' + mode:>24} {r['p50_ms']:>7.2f} {r['p99_ms']:>7.2f} {r['max_ms']:>7.2f} {ratio}")
    return {"scores_us": {k: {kk: round(vv, 3) for kk, vv in r.items()} for k, r in rows.items()},
            "decide_us": {k: {kk: round(vv, 3) for kk, vv in r.items()} for k, r in decide.items()},
            "decide_idle": idle, "decide_outcomes": outcomes, "decide_site": site,
            "calls_per_run": calls, "repeats": repeats, "quick": quick, "threads": 1,
            "model": what, "model_sha256": file_sha256(path),
            "commit": git_commit(),
            "machine": {"python": platform.python_version(), "numpy": np.__version__, "torch": torch.__version__,
                        "processor": platform.processor() or platform.machine(), "cpus": os.cpu_count()}}
