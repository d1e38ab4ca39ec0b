"""``python -m l2b_nav bench ros``: the policy node's decision latency, lockstep throughput and, fed like
on a robot, its command rate, over ROS.

Two modes, each with the bundled L2B-SARL beta = 0.2 model (an untrained network of the same size
when the bundled model is missing, said in the output), the policy node (one torch thread) in this
process, N = 20, episodes from the test cases; every figure is the median of ``repeats`` runs:

- **lockstep** (``trigger`` stamp): crowd_sim as a child process in lockstep mode.
  ``latency_p50_ms`` / ``latency_p99_ms``: per observation, from the moment the policy node holds
  both /humans and /odom of a stamp to the publication of /cmd_vel and /beep (conversion + planner).
  Target p99 <= 5 ms (the control period is 250 ms). ``sim_s_per_wall_s``: simulated seconds of
  finished episodes per wall second, from the first decision to the last episode record (start-up
  excluded). Target >= 20. Each repeat also runs the same cases with the node's freezing-robot guard and goal
  tie-break off (``guards_off``, the baseline of the defaults since 2026-12-20), in alternating order.
- **robot** (``trigger`` rate, wall time, no /clock): crowd_sim in realtime mode (real_time_factor 1, substeps 5)
  behind ``sensor_relay`` (both child processes), which re-publishes /odom at 50 Hz and /humans at
  10 Hz on stamps of their own, without velocities or ids (a leg detector: the policy estimates
  velocities by nearest neighbour). ``robot.latency_p50_ms`` / ``robot.latency_p99_ms``: per control
  tick, from the start of the tick's callback to the publication; ``robot.tick_to_publish_*``: from the
  tick's scheduled time to the publication. ``robot.cmd_vel_hz``: /cmd_vel messages per wall second
  between the first and the last decision, target the control rate (1 / time_step = 4 Hz) +- 10 %.
  Each repeat runs, on the same cases and in rotating order, the node's default (``prewarm`` 0.005 s: the
  planner scores the latest inputs 5 ms before each tick and discards the result), ``prewarm`` 0
  (``robot.prewarm_off``), the freezing-robot guard and goal tie-break off (``robot.guards_off``) and, with
  2 CPUs or more, the default with the policy node on a core of its own
  and crowd_sim and the relay on the others, as ``taskset -c`` would on a robot (``robot.pinned``; other
  processes of the machine are not kept off the policy's core). ``robot.tick_late_*``: how late the
  tick's callback began after its scheduled time (executor delays; not part of the latency).

With ``--baseline TREE`` (``python -m l2b_nav bench ros --baseline TREE``, e.g. a git worktree of efec798) the bench
measures instead the two defaults, lockstep and robot feed, of today's policy node and of that tree's, each run
in a fresh process of its tree, the two trees alternating (which goes first rotates per repeat), on the same model
file and cases: their p50 / p99 and the ratios baseline / today. crowd_sim and the relay, which only feed the
measured node, are today's in both.

With ``--faults`` (``python -m l2b_nav bench ros --faults``) the bench runs the robot feed alone, once, for 10 goals,
with crowd_sim injecting the issue-39 faults all together: a people sensor of range 4 m, position noise sigma
0.05 m and 10 % missed detections per frame (``sense.sensor``, the evaluator's model) and every command applied
one time step (0.25 s) late (``cmd_latency``). It reports the goals reached and the decision p99 (target >= 9 of
10 goals, p99 <= 5 ms).

With ``--match`` (``python -m l2b_nav bench ros --match``) the bench runs the robot feed for 10 cases on wall time
(the ideal sensor, the relay's clouds with velocities and ids) and the same cases offline in
``eval --loop robot --latency 0.1`` (``eval.robot_loop``), and reports on how many the outcomes match (target >=
9 of 10).

``python -m l2b_nav.bench.ros --soak 200`` runs both nodes as child processes for 200 lockstep
episodes and reports their resident memory after a warm-up and at the end (target growth < 20 MB).
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import yaml

from .sim import TREE_FIRST, check_tree, tree_commit

HUMANS = 20
TARGET_P99_MS = 5.0
TARGET_SPEEDUP = 20.0
TARGET_RSS_GROWTH_MB = 20.0


def _model(tmp: Path, model: Path | None = None) -> tuple[Path, str]:
    from l2b_nav.learn.planner import Planner, bundled_model_path

    if model is not None:
        return Path(model), f"model file {model}"
    bundled = bundled_model_path("l2b_sarl", 0.2)
    if bundled.is_file():
        return bundled, "bundled l2b_sarl beta=0.2"
    return Planner.untrained("l2b_sarl").save(tmp / "untrained.pt"), "UNTRAINED l2b_sarl (bundled model missing)"


ROBOT_REMAPS = ["-r", "humans:=sim/humans", "-r", "odom:=sim/odom", "-r", "goal:=sim/goal", "-r",
                "clock:=sim/clock"]  # crowd_sim behind sensor_relay; its /clock out of the policy's way
ROBOT_SUBSTEPS = 5  # crowd_sim realtime moves the world in 0.05 s steps: closer to a robot's continuous motion


def _sim_child(tmp: Path, env_cfg, humans: int, episodes: int, first_case: int, log_name: str = "crowd_sim",
               mode: str = "lockstep", extra: list[str] | None = None):
    from l2b_nav.ros.launcher import Child, crowd_sim_params, node_argv

    params = tmp / f"{log_name}_params.yaml"
    params.write_text(yaml.safe_dump(crowd_sim_params(env_cfg, humans, mode, 1.0, episodes, first_case,
                                                      20.0 if mode == "lockstep" else 1.0, None)))
    return Child(log_name, node_argv("l2b_nav.ros.crowd_sim_node", ["--params-file", str(params), *(extra or [])]),
                 tmp, False)


#: the policy node's decision-time layers switched off (learn.progress), the lockstep baseline of each run
GUARDS_OFF = {"stall_window": 0.0, "goal_tiebreak": 0.0}


def measure(model: Path, humans: int, episodes: int, first_case: int, tmp: Path,
            policy_params: dict | None = None) -> dict:
    """One run over ROS; returns latency percentiles and throughput. ``policy_params``: policy node parameters
    other than its defaults."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from rclpy.signals import SignalHandlerOptions
    from std_msgs.msg import String

    from l2b_nav.learn.planner import load_planner
    from l2b_nav.ros.crowd_sim_node import EPISODE_QOS
    from l2b_nav.ros.policy_node import PolicyNode

    planner = load_planner(policy="l2b_sarl", model_path=model, num_threads=1)
    sim = _sim_child(tmp, planner.env_cfg, humans, episodes, first_case)
    ctx = rclpy.Context()
    rclpy.init(context=ctx, signal_handler_options=SignalHandlerOptions.NO)
    records = []
    try:
        listener = Node("bench_listener", context=ctx)
        listener.create_subscription(String, "crowd_sim/episode", lambda m: records.append(json.loads(m.data)),
                                     EPISODE_QOS)
        policy = PolicyNode(planner=planner, context=ctx, parameter_overrides=[
            Parameter("use_sim_time", value=True), Parameter("num_threads", value=1),
            Parameter("trigger", value="stamp"), *_robot(planner),
            *(Parameter(k, value=v) for k, v in (policy_params or {}).items())])
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(listener)
        ex.add_node(policy)
        deadline = time.monotonic() + 60 + episodes * 30
        t_first = None
        t_start = time.monotonic()
        while len(records) < episodes:
            ex.spin_once(timeout_sec=0.1)
            if t_first is None and policy.decisions:
                t_first = time.monotonic()
            if sim.poll() is not None:
                raise RuntimeError(f"crowd_sim exited with {sim.poll()}:\n{sim.tail()}")
            if time.monotonic() > deadline:
                raise RuntimeError(f"bench ros: timed out after {len(records)} episodes")
        wall = time.monotonic() - (t_first if t_first is not None else t_start)
        stats = policy.latency_stats()
        ex.shutdown()
        policy.destroy_node()
        listener.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
        sim.stop()
    sim_s = sum(r["time"] for r in records)
    return {"latency_p50_ms": stats["p50_ms"], "latency_p99_ms": stats["p99_ms"], "latency_max_ms": stats["max_ms"],
            "decisions": stats["decisions"], "sim_s": sim_s, "wall_s": wall, "sim_s_per_wall_s": sim_s / wall,
            "outcomes": {k: sum(r["result"] == k for r in records) for k in ("success", "collision", "timeout")},
            "cmd_timeouts": sum(r.get("cmd_timeouts", 0) for r in records)}


#: bench ros --faults: the issue-39 bar's sensing faults (crowd_sim's environment keys, sense.sensor) ...
FAULTS = {"sensor_range": 4.0, "position_noise": 0.05, "miss_rate": 0.1}
FAULT_LATENCY_S = 0.25  # ... and the command one time step late (crowd_sim's cmd_latency)
#: ... and what the policy node is told of them: its detector's noise and its robot's actuation delay
FAULT_POLICY_PARAMS = {"detection_noise": FAULTS["position_noise"], "actuation_delay": FAULT_LATENCY_S}
FAULT_GOALS = 10
TARGET_FAULT_GOALS = 9


def measure_robot(model: Path, humans: int, episodes: int, first_case: int, tmp: Path,
                  relay_args: tuple[str, ...] = ("-p", "velocities:=false", "-p", "ids:=false"),
                  policy_params: dict | None = None, substeps: int = ROBOT_SUBSTEPS, pin: bool = False,
                  faults: bool = False) -> dict:
    """One run fed like on a robot (crowd_sim realtime behind sensor_relay, no /clock): latency and rate.
    ``faults``: crowd_sim injects :data:`FAULTS` and :data:`FAULT_LATENCY_S`.

    ``pin``: the policy node gets a core of its own (the last CPU this process may use) and crowd_sim and
    the relay the others, as ``taskset -c`` would on a robot; needs 2 CPUs or more. The bench's listener
    shares the policy's process and core; nothing else is kept off that core."""
    from l2b_nav.learn.planner import load_planner
    from l2b_nav.ros.launcher import Child, node_argv

    planner = load_planner(policy="l2b_sarl", model_path=model, num_threads=1)
    allowed = sorted(os.sched_getaffinity(0))
    policy_cpu = pin_cpus(allowed) if pin else None
    try:
        if pin:  # children inherit the affinity at fork, and their threads at creation
            os.sched_setaffinity(0, set(allowed) - {policy_cpu})
        env = planner.env_cfg.replace(**FAULTS) if faults else planner.env_cfg
        sim = _sim_child(tmp, env, humans, episodes, first_case, "crowd_sim_rt", "realtime",
                         [*ROBOT_REMAPS, "-p", f"substeps:={substeps}",
                          *(["-p", f"cmd_latency:={FAULT_LATENCY_S}"] if faults else [])])
        relay = None
        try:
            relay = Child("sensor_relay", node_argv("l2b_nav.ros.sensor_relay", list(relay_args)), tmp, False)
            children_cpus = sorted(set(os.sched_getaffinity(sim.pid)) | set(os.sched_getaffinity(relay.pid)))
            if pin:  # this thread, and the ROS threads that rclpy.init starts, on the policy's core
                os.sched_setaffinity(0, {policy_cpu})
            out = _robot_run(planner, sim, relay, episodes, policy_params, substeps, policy_cpu)
        finally:  # whatever failed, no child outlives the run
            if relay is not None:
                relay.stop()
            sim.stop()
        return {**out, "children_cpus": children_cpus}
    finally:
        if pin:
            os.sched_setaffinity(0, set(allowed))


def pin_cpus(allowed: list[int]) -> int:
    """The CPU a pinned policy gets: the last one allowed; the others keep the rest."""
    if len(allowed) < 2:
        raise RuntimeError(f"bench ros: pinning the policy needs 2 CPUs or more, this process may use {allowed}")
    return allowed[-1]


def _robot(planner) -> list:
    """The policy node's robot parameters: the model's own robot (ros.launcher.robot_params)."""
    from rclpy.parameter import Parameter

    from l2b_nav.ros.launcher import robot_params

    return [Parameter(k, value=v) for k, v in robot_params(planner.env_cfg).items()]


def _robot_run(planner, sim, relay, episodes: int, policy_params: dict | None, substeps: int,
               policy_cpu: int | None) -> dict:
    import rclpy
    from geometry_msgs.msg import Twist
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from rclpy.signals import SignalHandlerOptions
    from std_msgs.msg import String

    from l2b_nav.ros.crowd_sim_node import CMD_QOS, EPISODE_QOS
    from l2b_nav.ros.policy_node import PolicyNode

    ctx = rclpy.Context()
    rclpy.init(context=ctx, signal_handler_options=SignalHandlerOptions.NO)
    records, cmd_times = [], []
    try:
        listener = Node("bench_listener", context=ctx)
        listener.create_subscription(String, "crowd_sim/episode", lambda m: records.append(json.loads(m.data)),
                                     EPISODE_QOS)
        listener.create_subscription(Twist, "cmd_vel", lambda m: cmd_times.append(time.monotonic()), CMD_QOS)
        policy = PolicyNode(planner=planner, context=ctx, parameter_overrides=[
            Parameter("num_threads", value=1), *_robot(planner),
            *(Parameter(k, value=v) for k, v in (policy_params or {}).items())])
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(listener)
        ex.add_node(policy)
        deadline = time.monotonic() + 60 + episodes * 40
        first = last = None
        while len(records) < episodes:
            ex.spin_once(timeout_sec=0.1)
            if policy.decisions:
                first = first if first is not None else (time.monotonic(), len(cmd_times), policy.decisions)
                last = (time.monotonic(), len(cmd_times), policy.decisions)
            for child in (sim, relay):
                if child.poll() is not None:
                    raise RuntimeError(f"{child.name} exited with {child.poll()}:\n{child.tail()}")
            if time.monotonic() > deadline:
                raise RuntimeError(f"bench ros (robot): timed out after {len(records)} episodes")
        stats = policy.latency_stats()
        trigger, rate, sim_time = policy._trigger(), policy.control_rate, policy.get_parameter("use_sim_time").value
        prewarm = policy.p["prewarm"]
        ex.shutdown()
        policy.destroy_node()
        listener.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
    if trigger != "rate" or sim_time:
        raise RuntimeError(f"bench ros (robot): the policy ran with trigger {trigger}, use_sim_time {sim_time}")
    window = [t for t in cmd_times if first[0] - 0.5 <= t <= last[0]]  # from the first decision on
    hz = (len(window) - 1) / (window[-1] - window[0]) if len(window) > 1 else 0.0
    return {"latency_p50_ms": stats["p50_ms"], "latency_p99_ms": stats["p99_ms"], "latency_max_ms": stats["max_ms"],
            "decisions": stats["decisions"], "cmd_vel_hz": hz, "control_rate_hz": rate,
            "wall_s": last[0] - first[0], "prewarm_s": prewarm, "prewarms": stats.get("prewarms", 0),
            **{k: stats.get(k, 0.0) for k in ("tick_late_p50_ms", "tick_late_p99_ms", "tick_to_publish_p50_ms",
                                              "tick_to_publish_p99_ms")},
            "outcomes": {k: sum(r["result"] == k for r in records) for k in ("success", "collision", "timeout")},
            "episodes": [{k: r.get(k) for k in ("case", "result", "time")} for r in records],
            "substeps": substeps, "policy_cpu": policy_cpu}


def _rotated(order: list[str], i: int) -> list[str]:
    """``order`` started at its ``i``-th entry (mod its length): repeat i's sequence of variants."""
    k = i % len(order)
    return order[k:] + order[:k]


#: one paired run of the tree of argv[1]: its policy node's lockstep and robot-feed defaults, as one JSON line
PAIR_RUN = TREE_FIRST + """
import tempfile
from pathlib import Path
from l2b_nav.bench.ros import HUMANS, measure, measure_robot
model, episodes, robot_episodes, first = Path(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4]), int(sys.argv[5])
with tempfile.TemporaryDirectory(prefix='l2b_bench_ros_') as d:
    lockstep = measure(model, HUMANS, episodes, first, Path(d))
    robot = measure_robot(model, HUMANS, robot_episodes, first + 1000, Path(d))
print(json.dumps({'lockstep': lockstep, 'robot': robot}))
"""
PAIRED = ("latency_p50_ms", "latency_p99_ms")


def _pair_run(tree: Path, model: Path, episodes: int, robot_episodes: int, first_case: int) -> dict:
    """:data:`PAIR_RUN` of ``tree`` in a new process: {"lockstep": measure(...), "robot": measure_robot(...)}."""
    import subprocess

    cmd = [sys.executable, "-c", PAIR_RUN, str(tree), str(model), str(episodes), str(robot_episodes), str(first_case)]
    done = subprocess.run(cmd, capture_output=True, text=True, cwd=tree)
    if done.returncode != 0:
        raise RuntimeError(f"bench ros of {tree} failed ({done.returncode}): {done.stderr.strip()[-600:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def _brief(runs: list[dict]) -> list[dict]:
    """Each paired run's latencies and outcomes, per mode."""
    return [{mode: {k: r[mode][k] for k in (*PAIRED, "outcomes")} for mode in ("lockstep", "robot")} for r in runs]


def compare(baseline: Path, repeats: int = 5, quick: bool = False, model: Path | None = None) -> dict:
    """Today's policy node against ``baseline``'s (a source tree), alternating, on the same model and cases."""
    from l2b_nav.provenance import file_sha256

    episodes, robot_episodes = (3, 1) if quick else (10, 2)
    today = Path(__file__).resolve().parents[2]
    trees = [today, check_tree(baseline)]
    runs: list[list[dict]] = [[], []]  # today's, the baseline's (by position: the two may be one tree)
    with tempfile.TemporaryDirectory(prefix="l2b_bench_ros_") as d:
        model, what = _model(Path(d), model)
        for i in range(repeats):
            for k in (0, 1) if i % 2 == 0 else (1, 0):
                runs[k].append(_pair_run(trees[k], model, episodes, robot_episodes, 3000 + 100 * i))
        sha = file_sha256(model)
    now, then = ({mode: {k: statistics.median(r[mode][k] for r in rs) for k in PAIRED}
                  for mode in ("lockstep", "robot")} for rs in runs)
    base = trees[1]
    out = {"humans": HUMANS, "repeats": repeats, "episodes_per_run": episodes, "robot_episodes_per_run": robot_episodes,
           "model": what, "model_sha256": sha, "cpus": os.cpu_count(), "loadavg_1min_after": os.getloadavg()[0],
           "commit": tree_commit(today), **now,
           "runs": _brief(runs[0]),
           "baseline": {"tree": str(base), "commit": tree_commit(base), **then, "runs": _brief(runs[1]),
                        "p99_ratio_baseline_over_today": {
                            m: then[m]["latency_p99_ms"] / now[m]["latency_p99_ms"]
                            for m in ("lockstep", "robot")}},
           "targets": {"latency_p99_ms": TARGET_P99_MS}}
    print(f"bench ros --baseline: N={HUMANS}, {repeats} run(s) per tree ({episodes} lockstep and {robot_episodes} "
          f"realtime episodes each), model: {what}; {os.cpu_count()} CPUs, load average "
          f"{out['loadavg_1min_after']:.1f} afterwards")
    print(f"{'figure [ms]':<34} {'today':>8} {'baseline':>9} {'base/today':>11} {'target':>7}")
    for mode, name in (("lockstep", "lockstep"), ("robot", "robot feed")):
        for k, q in (("latency_p50_ms", "p50"), ("latency_p99_ms", "p99")):
            a, b = now[mode][k], then[mode][k]
            print(f"{f'{name}: decision latency {q}':<34} {a:>8.2f} {b:>9.2f} {b / a:>10.2f}x "
                  f"{'<= 5' if q == 'p99' else '':>7}")
    print(f"today {tree_commit(today)}, baseline {tree_commit(base)} ({base})")
    return out


def run_faults(quick: bool = False, model: Path | None = None) -> dict:
    """The robot feed at N = 20 for :data:`FAULT_GOALS` goals with crowd_sim injecting the sensing faults and the
    command latency: goals reached and decision latency."""
    from l2b_nav.provenance import file_sha256, git_commit

    goals = 2 if quick else FAULT_GOALS
    t0 = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="l2b_bench_ros_") as d:
        tmp = Path(d)
        model, what = _model(tmp, model)
        # the detections keep the sensor's track ids, as the evaluator's sense.sensor gives them to the tracker:
        # the faults are range, noise, misses and latency, not association
        # the policy node is told its detector's noise, as the evaluator's robot knows it (sense.tracking)
        r = measure_robot(model, HUMANS, goals, 4000, tmp, relay_args=("-p", "velocities:=false"),
                          policy_params=FAULT_POLICY_PARAMS, faults=True)
        sha = file_sha256(model)
    out = {"humans": HUMANS, "goals": goals, "model": what, "model_sha256": sha, "commit": git_commit(),
           "faults": {**FAULTS, "cmd_latency": FAULT_LATENCY_S}, "policy_params": FAULT_POLICY_PARAMS,
           "first_case": 4000, "wall_s": time.monotonic() - t0,
           "cpus": os.cpu_count(), "loadavg_1min_after": os.getloadavg()[0], "robot": r,
           "goals_reached": r["outcomes"]["success"],
           "targets": {"goals_reached": TARGET_FAULT_GOALS if goals == FAULT_GOALS else None,
                       "latency_p99_ms": TARGET_P99_MS},
           "feed": "crowd_sim realtime (rtf 1, substeps 5) with the faults -> sensor_relay: /odom 50 Hz, /humans 10 Hz "
                   "with the sensor's track ids, without velocities, wall stamps, no /clock"}
    print(f"bench ros --faults: N={HUMANS}, {goals} goals, model: {what}; crowd_sim injects sensor_range "
          f"{FAULTS['sensor_range']:g} m, position_noise {FAULTS['position_noise']:g} m, miss_rate "
          f"{FAULTS['miss_rate']:g}, cmd_latency {FAULT_LATENCY_S:g} s; {os.cpu_count()} CPUs, load average "
          f"{out['loadavg_1min_after']:.1f} afterwards")
    print(f"{'figure':<42} {'value':>10} {'target':>12}")
    print(f"{'goals reached':<42} {r['outcomes']['success']:>7} / {goals:<2} {'>= 9 of 10':>12}")
    print(f"{'outcomes':<42} {json.dumps(r['outcomes']):>10}")
    print(f"{'decision latency p50 [ms]':<42} {r['latency_p50_ms']:>10.2f} {'':>12}")
    print(f"{'decision latency p99 [ms]':<42} {r['latency_p99_ms']:>10.2f} {'<= 5':>12}")
    print(f"{'tick -> publication p99 [ms]':<42} {r['tick_to_publish_p99_ms']:>10.2f} {'':>12}")
    print(f"{'cmd_vel rate [Hz]':<42} {r['cmd_vel_hz']:>10.2f} {'':>12}")
    return out


#: bench ros --match: cases on wall time against the offline robot loop at this latency (the realistic one)
MATCH_CASES, MATCH_FIRST_CASE, MATCH_LATENCY_S, TARGET_MATCH = 10, 6000, 0.1, 9


def run_match(quick: bool = False, model: Path | None = None) -> dict:
    """:data:`MATCH_CASES` test cases at N = 20 through the policy node's robot feed on wall time, and the same
    cases in the offline robot loop (``eval.robot_loop.run_loop`` at :data:`MATCH_LATENCY_S`): outcomes side by
    side and how many match."""
    from l2b_nav.eval.robot_loop import run_loop
    from l2b_nav.learn.planner import load_planner
    from l2b_nav.provenance import file_sha256, git_commit

    n_cases = 2 if quick else MATCH_CASES
    cases = list(range(MATCH_FIRST_CASE, MATCH_FIRST_CASE + n_cases))
    t0 = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="l2b_bench_ros_") as d:
        tmp = Path(d)
        model, what = _model(tmp, model)
        r = measure_robot(model, HUMANS, n_cases, MATCH_FIRST_CASE, tmp, relay_args=())
        sha = file_sha256(model)
        planner = load_planner(policy="l2b_sarl", model_path=model, num_threads=1)  # the node's guards: defaults
        worlds = run_loop(planner, planner.env_cfg.replace(num_humans=HUMANS), cases, MATCH_LATENCY_S)
    offline = {k: w.metrics for k, w in zip(cases, worlds)}
    rows = [{"case": e["case"], "ros": e["result"], "ros_time": e["time"],
             **({"offline": offline[e["case"]].outcome, "offline_time": round(offline[e["case"]].time, 6)}
                if e["case"] in offline else {"offline": None, "offline_time": None})} for e in r["episodes"]]
    matched = sum(row["ros"] == row["offline"] for row in rows)
    out = {"humans": HUMANS, "cases": cases, "model": what, "model_sha256": sha, "commit": git_commit(),
           "offline_latency_s": MATCH_LATENCY_S, "wall_s": time.monotonic() - t0, "cpus": os.cpu_count(),
           "loadavg_1min_after": os.getloadavg()[0], "rows": rows, "matched": matched,
           "target": TARGET_MATCH if n_cases == MATCH_CASES else None, "robot": {k: v for k, v in r.items()
                                                                              if k != "episodes"},
           "feed": "crowd_sim realtime (rtf 1, substeps 5) -> sensor_relay: /odom 50 Hz, /humans 10 Hz with "
                   "velocities and ids, wall stamps, no /clock; offline: eval --loop robot --latency "
                   f"{MATCH_LATENCY_S:g}"}
    print(f"bench ros --match: N={HUMANS}, cases {cases[0]}..{cases[-1]}, model: {what}; offline robot loop at "
          f"latency {MATCH_LATENCY_S:g} s; {os.cpu_count()} CPUs, load average {out['loadavg_1min_after']:.1f} "
          "afterwards")
    print(f"{'case':>6} {'ros (wall time)':>16} {'offline':>10}")
    for row in rows:
        print(f"{row['case']:>6} {row['ros']:>16} {str(row['offline']):>10}")
    print(f"outcomes matched: {matched} of {len(rows)} (target >= {TARGET_MATCH} of {MATCH_CASES})")
    return out


def run(repeats: int = 5, quick: bool = False, model: Path | None = None, prewarm: float = 0.005,
        baseline: Path | None = None, faults: bool = False, match: bool = False) -> dict:
    from l2b_nav.provenance import file_sha256, git_commit

    if repeats < 1:
        raise ValueError(f"repeats={repeats} is invalid: expected an integer >= 1")
    if faults + match + (baseline is not None) > 1:
        raise ValueError("--faults, --match and --baseline are invalid together: give one of them")
    if faults:
        return run_faults(quick, model)
    if match:
        return run_match(quick, model)
    if baseline is not None:
        return compare(baseline, repeats, quick, model)
    episodes = 3 if quick else 10
    robot_episodes = 1 if quick else 2
    with tempfile.TemporaryDirectory(prefix="l2b_bench_ros_") as d:
        tmp = Path(d)
        model, what = _model(tmp, model)
        sha = file_sha256(model)
        lock = {"default": [], "guards_off": []}
        for i in range(repeats):  # the node's default and its decision guards off, same cases, in turn
            for mode in _rotated(list(lock), i):
                lock[mode].append(measure(model, HUMANS, episodes, 1000 + 100 * i, tmp,
                                          GUARDS_OFF if mode == "guards_off" else None))
        runs, off_runs = lock["default"], lock["guards_off"]
        modes = {"default": [], "prewarm_off": [], "guards_off": [], "pinned": []}
        pin = len(os.sched_getaffinity(0)) >= 2
        order = [m for m in modes if pin or m != "pinned"]
        for i in range(repeats):  # the default, prewarm 0, guards off and the default pinned, same cases, in turn
            for mode in _rotated(order, i):
                params = {"prewarm": 0.0 if mode == "prewarm_off" else prewarm,
                          **(GUARDS_OFF if mode == "guards_off" else {})}
                modes[mode].append(measure_robot(model, HUMANS, robot_episodes, 2000 + 100 * i, tmp,
                                                 policy_params=params, pin=mode == "pinned"))
        robot_runs, cold_runs, pinned_runs = modes["default"], modes["prewarm_off"], modes["pinned"]
        unguarded_runs = modes["guards_off"]
    def medians(rs: list[dict], *keys: str) -> dict:
        return {k: statistics.median(r[k] for r in rs) for k in keys} if rs else {}

    med = medians(runs, "latency_p50_ms", "latency_p99_ms", "sim_s_per_wall_s")
    omed = medians(off_runs, "latency_p50_ms", "latency_p99_ms", "sim_s_per_wall_s")
    ends = ("tick_late_p50_ms", "tick_late_p99_ms", "tick_to_publish_p50_ms", "tick_to_publish_p99_ms")
    rmed = medians(robot_runs, "latency_p50_ms", "latency_p99_ms", "cmd_vel_hz", *ends)
    cmed = medians(cold_runs, "latency_p50_ms", "latency_p99_ms", *ends)
    pmed = medians(pinned_runs, "latency_p50_ms", "latency_p99_ms", "cmd_vel_hz", *ends)
    gmed = medians(unguarded_runs, "latency_p50_ms", "latency_p99_ms", "cmd_vel_hz", *ends)
    rate = robot_runs[0]["control_rate_hz"]
    load = os.getloadavg()[0]
    out = {"humans": HUMANS, "episodes_per_run": episodes, "repeats": repeats, "model": what,
           "model_sha256": sha, "commit": git_commit(), "threads": 1,
           "cpus": os.cpu_count(), "loadavg_1min_after": load,
           **med, "runs": runs,
           "guards_off": {**omed, "runs": off_runs, "policy_params": GUARDS_OFF,
                          "p50_ratio_default_over_off": med["latency_p50_ms"] / omed["latency_p50_ms"],
                          "what": "lockstep, the policy node's freezing-robot guard and goal tie-break off "
                                  "(learn.progress), the same cases"},
           "robot": {**rmed, "control_rate_hz": rate, "episodes_per_run": robot_episodes, "runs": robot_runs,
                     "prewarm_s": robot_runs[0]["prewarm_s"],
                     "prewarm_off": {**cmed, "runs": cold_runs,
                                     "p99_ratio_off_over_on": cmed["latency_p99_ms"] / rmed["latency_p99_ms"],
                                     "tick_to_publish_p99_ratio_off_over_on":
                                         cmed["tick_to_publish_p99_ms"] / rmed["tick_to_publish_p99_ms"]},
                     "guards_off": {**gmed, "runs": unguarded_runs, "policy_params": GUARDS_OFF,
                                    "p50_ratio_default_over_off": rmed["latency_p50_ms"] / gmed["latency_p50_ms"],
                                    "p99_ratio_default_over_off": rmed["latency_p99_ms"] / gmed["latency_p99_ms"]},
                     "pinned": {**pmed, "runs": pinned_runs,
                                "p99_ratio_shared_over_pinned": rmed["latency_p99_ms"] / pmed["latency_p99_ms"],
                                "what": "the default, the policy node pinned to one core and crowd_sim and the relay "
                                        "to the others (taskset -c)"} if pinned_runs else None,
                     "feed": "crowd_sim realtime (rtf 1) -> sensor_relay: /odom 50 Hz, /humans 10 Hz without "
                             "velocities and ids, wall stamps, no /clock"},
           "targets": {"latency_p99_ms": TARGET_P99_MS, "sim_s_per_wall_s": TARGET_SPEEDUP,
                       "robot.cmd_vel_hz": [0.9 * rate, 1.1 * rate]}}
    print(f"bench ros: N={HUMANS}, {repeats} run(s) per mode ({episodes} lockstep episodes, {robot_episodes} "
          f"realtime episodes each), model: {what}; {os.cpu_count()} CPUs, load average {load:.1f} afterwards "
          "(other processes inflate the p99)")
    print(f"{'figure':<42} {'median':>10} {'target':>12}")
    print(f"{'lockstep: decision latency p50 [ms]':<42} {med['latency_p50_ms']:>10.2f} {'':>12}")
    print(f"{'lockstep: decision latency p99 [ms]':<42} {med['latency_p99_ms']:>10.2f} {'<= 5':>12}")
    print(f"{'lockstep: sim s per wall s':<42} {med['sim_s_per_wall_s']:>10.1f} {'>= 20':>12}")
    print(f"{'lockstep, guards off: latency p50 [ms]':<42} {omed['latency_p50_ms']:>10.2f} {'':>12}")
    print(f"{'lockstep, guards off: latency p99 [ms]':<42} {omed['latency_p99_ms']:>10.2f} {'':>12}")
    print(f"{'robot feed: decision latency p50 [ms]':<42} {rmed['latency_p50_ms']:>10.2f} {'':>12}")
    print(f"{'robot feed: decision latency p99 [ms]':<42} {rmed['latency_p99_ms']:>10.2f} {'<= 5':>12}")
    print(f"{'robot feed: tick -> publication p50 [ms]':<42} {rmed['tick_to_publish_p50_ms']:>10.2f} {'':>12}")
    print(f"{'robot feed: tick -> publication p99 [ms]':<42} {rmed['tick_to_publish_p99_ms']:>10.2f} {'':>12}")
    for k, what in (("latency_p50_ms", "latency p50"), ("latency_p99_ms", "latency p99"),
                    ("tick_to_publish_p50_ms", "tick -> pub. p50"), ("tick_to_publish_p99_ms", "tick -> pub. p99")):
        print(f"{f'robot feed, prewarm 0: {what} [ms]':<42} {cmed[k]:>10.2f} {'':>12}")
    for k, what in (("latency_p50_ms", "latency p50"), ("latency_p99_ms", "latency p99")):
        print(f"{f'robot feed, guards off: {what} [ms]':<42} {gmed[k]:>10.2f} {'':>12}")
    for k, what in (("latency_p50_ms", "latency p50"), ("latency_p99_ms", "latency p99"),
                    ("tick_to_publish_p99_ms", "tick -> pub. p99")) if pmed else ():
        print(f"{f'robot feed, policy pinned: {what} [ms]':<42} {pmed[k]:>10.2f} "
              f"{'<= 5' if k == 'latency_p99_ms' else '':>12}")
    print(f"{'robot feed: /cmd_vel rate [Hz]':<42} {rmed['cmd_vel_hz']:>10.2f} "
          f"{f'{0.9 * rate:.2f}-{1.1 * rate:.2f}':>12}")
    ok = sum(r["outcomes"]["success"] for r in robot_runs)
    print(f"robot feed: {ok} of {repeats * robot_episodes} realtime episodes reached the goal")
    return out


def _rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    return float("nan")


def soak(episodes: int = 200, humans: int = HUMANS, warmup: int = 10, model: Path | None = None) -> dict:
    """Both nodes as child processes for ``episodes`` lockstep episodes; resident memory per node."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.signals import SignalHandlerOptions
    from std_msgs.msg import String

    from l2b_nav.learn.planner import load_planner
    from l2b_nav.ros.crowd_sim_node import EPISODE_QOS
    from l2b_nav.ros.launcher import Child, node_argv, robot_args

    tmp = Path(tempfile.mkdtemp(prefix="l2b_soak_"))
    model, what = _model(tmp, model)
    env_cfg = load_planner(policy="l2b_sarl", model_path=model).env_cfg
    ctx = rclpy.Context()
    rclpy.init(context=ctx, signal_handler_options=SignalHandlerOptions.NO)
    records = []
    node = Node("soak_listener", context=ctx)
    node.create_subscription(String, "crowd_sim/episode", lambda m: records.append(json.loads(m.data)), EPISODE_QOS)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    sim = _sim_child(tmp, env_cfg, humans, episodes, 0)
    pol = Child("policy", node_argv("l2b_nav.ros.policy_node", ["-p", f"model_path:={model}", "-p",
                                                                  "use_sim_time:=true", *robot_args(env_cfg)]),
                tmp, False)
    rss = {}
    t0 = time.monotonic()
    try:
        while len(records) < episodes:
            ex.spin_once(timeout_sec=0.2)
            if len(records) >= warmup and "warm" not in rss:
                rss["warm"] = {"crowd_sim": _rss_mb(sim.pid), "policy": _rss_mb(pol.pid)}
            for c in (sim, pol):
                if c.poll() is not None:
                    raise RuntimeError(f"{c.name} exited with {c.poll()} after {len(records)} episodes:\n{c.tail()}")
        rss["end"] = {"crowd_sim": _rss_mb(sim.pid), "policy": _rss_mb(pol.pid)}
    finally:
        codes = {"policy": pol.stop(), "crowd_sim": sim.stop()}
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    wall = time.monotonic() - t0
    growth = {k: rss["end"][k] - rss["warm"][k] for k in rss["end"]}
    out = {"episodes": len(records), "humans": humans, "model": what, "wall_s": wall,
           "sim_s": sum(r["time"] for r in records), "rss_mb": rss, "rss_growth_mb": growth, "exit_codes": codes,
           "outcomes": {k: sum(r["result"] == k for r in records) for k in ("success", "collision", "timeout")},
           "cmd_timeouts": sum(r.get("cmd_timeouts", 0) for r in records), "logs": str(tmp)}
    print(f"soak: {len(records)} lockstep episodes at N={humans} in {wall:.0f} s ({what}); exit codes {codes}")
    for k in ("crowd_sim", "policy"):
        print(f"  {k:<9} RSS after {warmup} episodes {rss['warm'][k]:7.1f} MB, at the end {rss['end'][k]:7.1f} MB, "
              f"growth {growth[k]:+.1f} MB (target < {TARGET_RSS_GROWTH_MB:g})")
    return out


if __name__ == "__main__":
    parser = argparse.ArgumentParser(prog="python -m l2b_nav.bench.ros", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--soak", type=int, default=0, metavar="EPISODES", help="soak run of this many episodes")
    parser.add_argument("--humans", type=int, default=HUMANS)
    parser.add_argument("--model", type=Path, default=None, help="model file (default: the bundled one)")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--json", type=Path, default=None)
    parser.add_argument("--prewarm", type=float, default=0.005, help="the policy's prewarm [s] in the robot runs")
    a = parser.parse_args()
    result = soak(a.soak, a.humans, model=a.model) if a.soak else run(a.repeats, a.quick, model=a.model,
                                                                       prewarm=a.prewarm)
    if a.json:
        a.json.write_text(json.dumps(result, indent=2) + "\n")
    sys.exit(0)
