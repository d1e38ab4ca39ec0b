"""``python -m l2b_nav bench ros``: the policy node's decision latency and lockstep throughput over ROS.

One run: crowd_sim as a child process (lockstep, N = 20, episodes from the test cases) and the policy
node (one torch thread) in this process, with the bundled L2B-SARL beta = 0.2 model (an untrained
network of the same size when the bundled model is missing, said in the output). Figures, each the
median of ``repeats`` runs:

- ``latency_p50_ms`` / ``latency_p99_ms``: per observation, from the moment the policy node holds
  both /humans and /odom of a stamp to the publication of /cmd_vel and /beep (conversion + planner).
  Target p99 <= 5 ms (the control period is 250 ms).
- ``sim_s_per_wall_s``: simulated seconds of finished episodes per wall second, from the first
  decision to the last episode record (start-up excluded). Target >= 20.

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


def _sim_child(tmp: Path, env_cfg, humans: int, episodes: int, first_case: int, log_name: str = "crowd_sim"):
    from l2b_nav.ros.launcher import Child, crowd_sim_params, node_argv

    params = tmp / f"{log_name}_params.yaml"
    params.write_text(yaml.safe_dump(crowd_sim_params(env_cfg, humans, "lockstep", 1.0, episodes, first_case,
                                                      20.0, None)))
    return Child(log_name, node_argv("l2b_nav.ros.crowd_sim_node", ["--params-file", str(params)]), tmp, False)


def measure(model: Path, humans: int, episodes: int, first_case: int, tmp: Path) -> dict:
    """One run over ROS; returns latency percentiles and throughput."""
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
            Parameter("use_sim_time", value=True), Parameter("num_threads", value=1)])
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


def run(repeats: int = 5, quick: bool = False, model: Path | None = None) -> dict:
    if repeats < 1:
        raise ValueError(f"repeats={repeats} is invalid: expected an integer >= 1")
    episodes = 3 if quick else 10
    with tempfile.TemporaryDirectory(prefix="l2b_bench_ros_") as d:
        tmp = Path(d)
        model, what = _model(tmp, model)
        runs = [measure(model, HUMANS, episodes, 1000 + 100 * i, tmp) for i in range(repeats)]
    med = {k: statistics.median(r[k] for r in runs) for k in ("latency_p50_ms", "latency_p99_ms",
                                                             "sim_s_per_wall_s")}
    load = os.getloadavg()[0]
    out = {"humans": HUMANS, "episodes_per_run": episodes, "repeats": repeats, "model": what, "threads": 1,
           "cpus": os.cpu_count(), "loadavg_1min_after": load,
           **med, "runs": runs, "targets": {"latency_p99_ms": TARGET_P99_MS, "sim_s_per_wall_s": TARGET_SPEEDUP}}
    print(f"bench ros: N={HUMANS}, {episodes} lockstep episodes per run, {repeats} run(s), model: {what}; "
          f"{os.cpu_count()} CPUs, load average {load:.1f} afterwards (other processes inflate the p99)")
    print(f"{'figure':<34} {'median':>10} {'target':>10}")
    print(f"{'decision latency p50 [ms]':<34} {med['latency_p50_ms']:>10.2f} {'':>10}")
    print(f"{'decision latency p99 [ms]':<34} {med['latency_p99_ms']:>10.2f} {'<= 5':>10}")
    print(f"{'lockstep sim s per wall s':<34} {med['sim_s_per_wall_s']:>10.1f} {'>= 20':>10}")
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
    from l2b_nav.ros.launcher import Child, node_argv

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
                                                                  "use_sim_time:=true"]), tmp, False)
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
    a = parser.parse_args()
    result = soak(a.soak, a.humans, model=a.model) if a.soak else run(a.repeats, a.quick, model=a.model)
    if a.json:
        a.json.write_text(json.dumps(result, indent=2) + "\n")
    sys.exit(0)
