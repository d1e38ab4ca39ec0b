"""``python -m l2b_nav bench sim``: environment steps per second of the crowd simulator.

For N = 5, 10, 15, 20 humans a robot takes uniformly random actions from the 17-action set
(one seeded generator per run, so every run sees the same episodes) in ``CrowdNavEnv``; when an
episode ends the env is reset and the loop goes on. The headline figure, ``sim_steps_per_s``,
is steps divided by the wall time of the whole loop, **resets included** (scenario generation
and building the RVO2 simulator are part of the cost of an episode). ``step_only_per_s``
excludes the time spent in ``reset``. Each figure is the median of ``repeats`` runs. One
process, one thread, no torch: this measures the simulator alone.
"""
from __future__ import annotations

import os
import platform
import statistics
import sys
import time

import numpy as np

NUM_HUMANS = (5, 10, 15, 20)
TARGET_N20 = 5000.0  # steps/s at N = 20 (issue 2, section 4)
SEED = 0


def measure(num_humans: int, steps: int, seed: int = SEED) -> dict:
    """One run: ``steps`` env steps with random actions; returns timings and episode counts."""
    from l2b_nav.sim.env import CrowdNavEnv

    env = CrowdNavEnv(num_humans=num_humans)
    rng = np.random.default_rng(seed)
    actions = rng.integers(env.action_space.n, size=steps).tolist()
    clock = time.perf_counter
    t_reset = 0.0
    start = clock()
    env.reset(seed=seed)
    t_reset += clock() - start
    episodes = 0
    step = env.step
    for a in actions:
        _, _, terminated, truncated, _ = step(a)
        if terminated or truncated:
            t0 = clock()
            env.reset()
            t_reset += clock() - t0
            episodes += 1
    total = clock() - start
    return {"steps_per_s": steps / total, "step_only_per_s": steps / (total - t_reset),
            "reset_ms": 1e3 * t_reset / (episodes + 1), "episodes": episodes}


def run(repeats: int = 5, quick: bool = False) -> dict:
    """Median steps/s per N over ``repeats`` runs; prints a table and returns the figures."""
    if repeats < 1:
        raise ValueError(f"repeats={repeats} is invalid: expected an integer >= 1")
    steps = 500 if quick else 5000
    measure(5, 200)  # warm-up: imports, first RVO2 simulator
    rows = {}
    for n in NUM_HUMANS:
        runs = [measure(n, steps) for _ in range(repeats)]
        rows[n] = {key: statistics.median(r[key] for r in runs) for key in runs[0]}
    print(f"crowd simulator, random 17-action robot, {steps} steps per run, median of {repeats} runs")
    print("(steps/s includes env.reset at episode ends; 'step only' leaves reset time out)")
    print(f"{'N':>3} {'steps/s':>10} {'step only':>10} {'reset ms':>9} {'episodes':>9}")
    for n, r in rows.items():
        print(f"{n:>3} {r['steps_per_s']:>10.0f} {r['step_only_per_s']:>10.0f} {r['reset_ms']:>9.2f} "
              f"{r['episodes']:>9.0f}")
    n20 = rows[20]["steps_per_s"]
    verdict = "meets" if n20 >= TARGET_N20 else "misses"
    print(f"N=20: {n20:.0f} steps/s {verdict} the target of {TARGET_N20:.0f} steps/s")
    return {
        "sim_steps_per_s": {str(n): round(r["steps_per_s"], 1) for n, r in rows.items()},
        "step_only_per_s": {str(n): round(r["step_only_per_s"], 1) for n, r in rows.items()},
        "reset_ms": {str(n): round(r["reset_ms"], 3) for n, r in rows.items()},
        "episodes_per_run": {str(n): r["episodes"] for n, r in rows.items()},
        "resets_included": True,
        "repeats": repeats,
        "steps_per_run": steps,
        "quick": quick,
        "policy": f"uniform random over the 17 actions, numpy seed {SEED}; env.reset(seed={SEED})",
        "target_n20_steps_per_s": TARGET_N20,
        "meets_target": n20 >= TARGET_N20,
        "torch_imported": "torch" in sys.modules,
        "machine": {"python": platform.python_version(), "numpy": np.__version__,
                    "processor": platform.processor() or platform.machine(), "cpus": os.cpu_count()},
    }
