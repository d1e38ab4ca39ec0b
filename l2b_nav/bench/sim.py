"""``python -m l2b_nav bench sim``: environment steps per second of the crowd simulator.

For N = 5, 10, 15, 20 humans a robot takes uniformly random actions from the 17-action set
(one seeded generator per run, so every run sees the same episodes) in ``CrowdNavEnv``; when an
episode ends the env is reset and the loop goes on. The headline figure, ``sim_steps_per_s``,
is steps divided by the wall time of the whole loop, **resets included** (scenario generation
and building the RVO2 simulator are part of the cost of an episode). ``step_only_per_s``
excludes the time spent in ``reset``. Each figure is the median of ``repeats`` runs. One
process, one thread, no torch: this measures the simulator alone.

``rvo_floor_per_s`` is the floor of any simulator built on pyrvo: steps per second of a loop that does only the
crowd's unavoidable RVO2 calls per step (set N preferred velocities, ``do_step``, read N velocities) on the same
layouts, with nothing computed in Python. No bookkeeping, reward or robot can make a step faster than that, so
``rvo_floor_per_s`` / the baseline's ``step_only_per_s`` bounds the speed-up any pure-Python change can reach.

``--baseline TREE`` times another source tree of l2b_nav (e.g. a ``git worktree`` of an older
commit) in the same run: today's tree and the baseline's each run :func:`measure` in a worker
process of their own (the tree first on ``sys.path``, the editable install's finder removed), the
runs alternating A B A B ..., and the table adds the baseline's medians and today / baseline.
"""
from __future__ import annotations

import json
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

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


def measure_floor(num_humans: int, steps: int, seed: int = SEED, episode_steps: int = 100) -> float:
    """Steps/s of the crowd's RVO2 calls alone (module docstring), over ``steps`` steps of ``episode_steps`` each
    from layouts of ``env.reset``; preferred velocities are each episode's first (nothing else is computed)."""
    from collections import deque

    import pyrvo

    from l2b_nav.sim.env import CrowdNavEnv

    env = CrowdNavEnv(num_humans=num_humans)
    env.reset(seed=seed)
    to_tuple, clock, done, spent = pyrvo.Vector2.to_tuple, time.perf_counter, 0, 0.0
    while done < steps:
        crowd = env.world.crowd
        sim, ids, pref = crowd._sim, range(crowd.n), crowd.preferred_velocities().tolist()
        k = min(episode_steps, steps - done)
        start = clock()
        for _ in range(k):
            deque(map(sim.set_agent_pref_velocity, ids, pref), maxlen=0)
            sim.do_step()
            [*map(to_tuple, map(sim.get_agent_velocity, ids))]
        spent += clock() - start
        done += k
        env.reset()
    return steps / spent


#: the start of a ``python -c`` program that imports l2b_nav from the source tree of argv[1] (editable finders
#: removed, so an installed checkout does not shadow it)
TREE_FIRST = """
import json, sys
sys.meta_path[:] = [f for f in sys.meta_path if 'editable' not in repr(f).lower()]
sys.path.insert(0, sys.argv[1])
"""
#: a worker of that tree: one measure(n, steps) per input line "n steps", answered as a JSON line
WORKER = TREE_FIRST + """
from l2b_nav.bench.sim import measure
measure(5, 200)
print(json.dumps({'ready': True}), flush=True)
for line in sys.stdin:
    n, steps = map(int, line.split())
    print(json.dumps(measure(n, steps)), flush=True)
"""


class Worker:
    """A process measuring the simulator of source tree ``tree``."""

    def __init__(self, tree: Path):
        self.tree = tree
        self.proc = subprocess.Popen([sys.executable, "-c", WORKER, str(tree)], stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, text=True)
        self._answer()

    def _answer(self) -> dict:
        line = self.proc.stdout.readline()
        if not line:
            raise RuntimeError(f"the bench worker of {self.tree} stopped (see its error above)")
        return json.loads(line)

    def measure(self, num_humans: int, steps: int) -> dict:
        self.proc.stdin.write(f"{num_humans} {steps}\n")
        self.proc.stdin.flush()
        return self._answer()

    def close(self) -> None:
        self.proc.stdin.close()
        self.proc.wait()


def tree_commit(tree: Path) -> str | None:
    """``git rev-parse HEAD`` of ``tree`` (None outside git)."""
    out = subprocess.run(["git", "-C", str(tree), "rev-parse", "HEAD"], capture_output=True, text=True)
    return out.stdout.strip() if out.returncode == 0 else None


def medians(runs: list[dict]) -> dict:
    """The median of every figure of :func:`measure` over ``runs``."""
    return {key: statistics.median(r[key] for r in runs) for key in runs[0]}


def run_against(baseline: Path, repeats: int, steps: int) -> tuple[dict, dict]:
    """Per N, the medians of today's tree and of ``baseline``, their runs alternating (A B A B ...)."""
    today = Path(__file__).resolve().parents[2]
    workers = [Worker(today), Worker(baseline)]
    rows, base_rows = {}, {}
    try:
        for n in NUM_HUMANS:
            runs = [[w.measure(n, steps) for w in workers] for _ in range(repeats)]
            rows[n], base_rows[n] = medians([a for a, _ in runs]), medians([b for _, b in runs])
    finally:
        for w in workers:
            w.close()
    return rows, base_rows


def check_tree(baseline: Path) -> Path:
    """``baseline`` resolved, once it is known to hold l2b_nav's simulator bench."""
    baseline = Path(baseline).resolve()
    if not (baseline / "l2b_nav" / "bench" / "sim.py").is_file():
        raise ValueError(f"--baseline {baseline} is invalid: expected a source tree of l2b_nav "
                         "(a checkout or git worktree holding l2b_nav/bench/sim.py)")
    return baseline


def run(repeats: int = 5, quick: bool = False, baseline: Path | None = None) -> dict:
    """Median steps/s per N over ``repeats`` runs (and of a ``baseline`` tree); prints a table, returns the figures."""
    if repeats < 1:
        raise ValueError(f"repeats={repeats} is invalid: expected an integer >= 1")
    steps = 500 if quick else 5000
    if baseline is not None:
        baseline = check_tree(baseline)
        rows, base_rows = run_against(baseline, repeats, steps)
    else:
        measure(5, 200)  # warm-up: imports, first RVO2 simulator
        rows = {n: medians([measure(n, steps) for _ in range(repeats)]) for n in NUM_HUMANS}
    measure_floor(5, 200)  # warm-up
    floor = {n: statistics.median(measure_floor(n, steps) for _ in range(repeats)) for n in NUM_HUMANS}
    print(f"crowd simulator, random 17-action robot, {steps} steps per run, median of {repeats} runs")
    if baseline is not None:
        print(f"today: {Path(__file__).resolve().parents[2]} (commit {tree_commit(Path(__file__).parent)})")
    print("(steps/s includes env.reset at episode ends; 'step only' leaves reset time out)")
    print(f"{'N':>3} {'steps/s':>10} {'step only':>10} {'reset ms':>9} {'episodes':>9} {'RVO2 floor':>11}")
    for n, r in rows.items():
        print(f"{n:>3} {r['steps_per_s']:>10.0f} {r['step_only_per_s']:>10.0f} {r['reset_ms']:>9.2f} "
              f"{r['episodes']:>9.0f} {floor[n]:>11.0f}")
    n20 = rows[20]["steps_per_s"]
    verdict = "meets" if n20 >= TARGET_N20 else "misses"
    print(f"N=20: {n20:.0f} steps/s {verdict} the target of {TARGET_N20:.0f} steps/s")
    result = {
        "sim_steps_per_s": {str(n): round(r["steps_per_s"], 1) for n, r in rows.items()},
        "step_only_per_s": {str(n): round(r["step_only_per_s"], 1) for n, r in rows.items()},
        "reset_ms": {str(n): round(r["reset_ms"], 3) for n, r in rows.items()},
        "episodes_per_run": {str(n): r["episodes"] for n, r in rows.items()},
        "rvo_floor_per_s": {str(n): round(v, 1) for n, v in floor.items()},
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
    if baseline is not None:
        result["baseline"] = compare(rows, base_rows, baseline)
        bound = {str(n): round(floor[n] / base_rows[n]["step_only_per_s"], 3) for n in rows}
        result["baseline"]["ratio_floor_over_step_only"] = bound
        print("the RVO2 floor / the baseline's step only (the most any pure-Python step could gain): "
              + ", ".join(f"N={n} {v:.2f}x" for n, v in bound.items()))
    return result


def compare(rows: dict, base_rows: dict, tree: Path) -> dict:
    """Prints and returns the baseline's medians and today / baseline per N."""
    ratio = {n: rows[n]["step_only_per_s"] / base_rows[n]["step_only_per_s"] for n in rows}
    ratio_all = {n: rows[n]["steps_per_s"] / base_rows[n]["steps_per_s"] for n in rows}
    commit = tree_commit(tree)
    print(f"baseline {tree} (commit {commit}), runs alternating with today's")
    print(f"{'N':>3} {'steps/s':>10} {'step only':>10} {'today/base':>11} {'(step only)':>11}")
    for n, r in base_rows.items():
        print(f"{n:>3} {r['steps_per_s']:>10.0f} {r['step_only_per_s']:>10.0f} {ratio_all[n]:>11.2f} {ratio[n]:>11.2f}")
    return {"tree": str(tree), "commit": commit,
            "sim_steps_per_s": {str(n): round(r["steps_per_s"], 1) for n, r in base_rows.items()},
            "step_only_per_s": {str(n): round(r["step_only_per_s"], 1) for n, r in base_rows.items()},
            "ratio_steps_per_s": {str(n): round(v, 3) for n, v in ratio_all.items()},
            "ratio_step_only": {str(n): round(v, 3) for n, v in ratio.items()}}
