"""``python -m l2b_nav demo``: start crowd_sim + policy as child processes, summarise the episodes.

No ``ros2 launch``: this plain script writes a params file for crowd_sim (the model's own environment
parameters at the chosen density), starts both nodes with ``sys.executable -m ...``, listens to
``/crowd_sim/episode``, prints one line per episode and a summary table, and stops its children with
SIGINT when done or on Ctrl-C. Exit status: 0 when all episodes ran, 1 when a child died (its log tail
is printed), 3 on a wall-clock timeout, 130 on Ctrl-C.
"""
from __future__ import annotations

import argparse
import json
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

from l2b_nav.learn.progress import DEPLOYED_TIEBREAK, DEPLOYED_WINDOW, check_tiebreak, check_window

CHILD_STOP_S = 15.0  # wall seconds a child gets to exit after SIGINT before it is killed


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--humans", type=int, default=20, help="pedestrians N (default 20)")
    p.add_argument("--policy", choices=("l2b_sarl", "sarl"), default="l2b_sarl", help="policy (default l2b_sarl)")
    p.add_argument("--beta", type=float, default=0.2, help="beta of the bundled model, 0.1..0.4 (default 0.2)")
    p.add_argument("--model", type=Path, default=None, help="model file instead of the bundled one")
    p.add_argument("--kinematics", choices=("holonomic", "unicycle"), default="holonomic",
                   help="the bundled model's robot (default holonomic); the nodes run the model's own robot")
    p.add_argument("--episodes", type=int, default=5, help="episodes to run (default 5)")
    p.add_argument("--first-case", type=int, default=0, help="test-case index of the first episode (default 0)")
    p.add_argument("--mode", choices=("lockstep", "realtime"), default="lockstep", help="crowd_sim mode")
    p.add_argument("--real-time-factor", type=float, default=1.0, metavar="F",
                   help="crowd_sim's real_time_factor in realtime mode: simulated seconds per wall second (default 1)")
    p.add_argument("--cmd-timeout", type=float, default=5.0,
                   help="crowd_sim's cmd_timeout in wall seconds (default 5)")
    p.add_argument("--num-threads", type=int, default=1, metavar="N",
                   help="the policy node's num_threads: torch threads of its value network (default 1)")
    p.add_argument("--stall-window", type=float, default=DEPLOYED_WINDOW, metavar="S",
                   help=f"the policy node's freezing-robot guard stall_window in seconds, 0 = off (default "
                        f"{DEPLOYED_WINDOW:g}, the node's own; eval's default is 0)")
    p.add_argument("--goal-tiebreak", type=float, default=DEPLOYED_TIEBREAK, metavar="M",
                   help=f"the policy node's goal tie-break goal_tiebreak, a value margin, 0 = off (default "
                        f"{DEPLOYED_TIEBREAK:g}, the node's own; eval's default is 0)")
    p.add_argument("--compliance", type=float, default=None, metavar="C",
                   help="crowd_sim: each pedestrian obeys beeps with this probability (default: the model's world)")
    p.add_argument("--reaction", choices=("evac", "steer", "gaussian"), default=None,
                   help="crowd_sim: how a beeped pedestrian reacts (default: the model's world)")
    p.add_argument("--site-memory", action="store_true",
                   help="the policy node's site_memory: remember over the episodes whether this crowd obeys beeps "
                        "(l2b_nav.learn.site); the site's last verdict is printed at the end")
    p.add_argument("--site-memory-file", type=Path, default=None, metavar="FILE",
                   help="with --site-memory: keep the site's memory in this JSON file across runs")
    p.add_argument("--plots", type=Path, default=None, help="write one trajectory figure per episode here")
    p.add_argument("--json", type=Path, default=None, help="write episode records and the summary here")
    p.add_argument("--log-dir", type=Path, default=None, help="children's logs (default: a temporary folder)")
    p.add_argument("--timeout", type=float, default=None, help="wall-clock limit in seconds (default: generous)")
    p.add_argument("--verbose", action="store_true", help="show the nodes' own log lines")


def _check(args) -> None:
    if not 0 <= args.humans <= 50:
        raise ValueError(f"--humans={args.humans} is invalid: expected an integer in [0, 50]")
    if not 0.1 <= args.beta <= 0.4:
        raise ValueError(f"--beta={args.beta} is invalid: expected a number in [0.1, 0.4]")
    if args.episodes < 1:
        raise ValueError(f"--episodes={args.episodes} is invalid: expected an integer >= 1")
    if args.first_case < 0:
        raise ValueError(f"--first-case={args.first_case} is invalid: expected an integer >= 0")
    if not (0.01 <= args.real_time_factor <= 1000):
        raise ValueError(f"--real-time-factor={args.real_time_factor} is invalid: expected a number in [0.01, 1000]")
    if not 0.01 <= args.cmd_timeout <= 600:
        raise ValueError(f"--cmd-timeout={args.cmd_timeout} is invalid: expected seconds in [0.01, 600]")
    if not 1 <= args.num_threads <= 64:
        raise ValueError(f"--num-threads={args.num_threads} is invalid: expected an integer in [1, 64]")
    check_window(args.stall_window, "--stall-window")
    check_tiebreak(args.goal_tiebreak, "--goal-tiebreak")
    if args.site_memory_file is not None and not args.site_memory:
        raise ValueError(f"--site-memory-file={args.site_memory_file} is invalid without --site-memory: add "
                         "--site-memory, or drop the file")
    if args.site_memory and args.policy != "l2b_sarl":
        raise ValueError(f"--site-memory is invalid with --policy={args.policy}: it needs an L2B-SARL model "
                         "(--policy l2b_sarl)")
    if args.site_memory and args.kinematics != "holonomic":
        raise ValueError(f"--site-memory is invalid with --kinematics={args.kinematics}: the site's beep-trusting "
                         "model is holonomic")
    if args.compliance is not None and not 0.0 <= args.compliance <= 1.0:
        raise ValueError(f"--compliance={args.compliance} is invalid: expected a probability in [0, 1]")


def model_env(policy: str, beta: float, model: Path | None, kinematics: str = "holonomic"):
    """(model path, EnvConfig it was trained with); ModelError if missing or corrupt."""
    from l2b_nav.learn.planner import bundled_model_path, load_planner

    path = Path(model).resolve() if model is not None else bundled_model_path(policy, beta, kinematics)
    planner = load_planner(policy=policy, beta=beta, model_path=path if model is not None else None,
                           kinematics=kinematics)
    return path, planner.env_cfg


def robot_params(env_cfg) -> dict:
    """The policy node's robot parameters: the robot the model was trained for (so it covers it)."""
    values = {"kinematics": env_cfg.kinematics, "robot_radius": float(env_cfg.robot_radius),
              "v_pref": float(env_cfg.v_pref), "accel_max": float(env_cfg.accel_max)}
    if env_cfg.unicycle:
        values.update(omega_max=float(env_cfg.omega_max), angular_accel_max=float(env_cfg.angular_accel_max))
    return values


def robot_args(env_cfg) -> list[str]:
    """:func:`robot_params` as ``-p name:=value`` arguments."""
    return [arg for k, v in robot_params(env_cfg).items()
            for arg in ("-p", f"{k}:={v!r}" if isinstance(v, float) else f"{k}:={v}")]


def crowd_sim_params(env_cfg, humans: int, mode: str, real_time_factor: float, episodes: int, first_case: int,
                     cmd_timeout: float, plots: Path | None, world: dict | None = None) -> dict:
    """The ``crowd_sim: ros__parameters:`` mapping: the model's environment at density ``humans``, with the
    world-only changes of ``world`` (``compliance``, ``reaction``)."""
    values = env_cfg.replace(num_humans=humans, **(world or {})).to_dict()
    values.update(mode=mode, real_time_factor=float(real_time_factor), episodes=int(episodes),
                  first_case=int(first_case), cmd_timeout=float(cmd_timeout),
                  plots_dir=str(plots.resolve()) if plots else "")
    return {"crowd_sim": {"ros__parameters": values}}


class Child:
    """One node process with its log file."""

    def __init__(self, name: str, argv: list[str], log_dir: Path, verbose: bool):
        self.name = name
        self.log_path = log_dir / f"{name}.log"
        self._log = None if verbose else open(self.log_path, "wb")
        out = None if verbose else self._log
        # Own session: a Ctrl-C in the terminal reaches the launcher only, which then stops the children.
        self.proc = subprocess.Popen(argv, stdout=out, stderr=subprocess.STDOUT if out else None,
                                     stdin=subprocess.DEVNULL, start_new_session=True)

    @property
    def pid(self) -> int:
        return self.proc.pid

    def poll(self):
        return self.proc.poll()

    def stop(self) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(CHILD_STOP_S)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        if self._log is not None:
            self._log.close()
        return self.proc.returncode

    def tail(self, lines: int = 15) -> str:
        try:
            return "\n".join(self.log_path.read_text(errors="replace").splitlines()[-lines:])
        except OSError:
            return "(no log)"


def node_argv(module: str, ros_args: list[str]) -> list[str]:
    return [sys.executable, "-m", module, "--ros-args", *ros_args]


def format_episode(rec: dict, total: int) -> str:
    sep = rec.get("min_separation")
    sep_s = "    -   " if sep is None else f"{sep:7.3f} m"
    return (f"episode {rec['episode'] + 1:3d}/{total}  case {rec['case']:5d}  {rec['result']:<9s} "
            f"t={rec['time']:6.2f} s  beeps {rec['beeps']:3d}  min_sep {sep_s}  path {rec['path_length']:6.2f} m")


def summarise(records: list[dict]) -> dict:
    n = len(records)
    if n == 0:
        return {"episodes": 0}
    count = {k: sum(r["result"] == k for r in records) for k in ("success", "collision", "timeout")}
    ok = [r["time"] for r in records if r["result"] == "success"]
    steps = sum(r.get("steps", 0) for r in records)
    seps = [r["min_separation"] for r in records if r.get("min_separation") is not None]
    return {"episodes": n, "success": count["success"] / n, "collision": count["collision"] / n,
            "timeout": count["timeout"] / n, "time": sum(ok) / len(ok) if ok else None,
            "beeps": sum(r["beeps"] for r in records), "beep_frequency": sum(r["beeps"] for r in records) / steps
            if steps else 0.0, "min_separation": sum(seps) / len(seps) if seps else None,
            "sim_time": sum(r["time"] for r in records),
            "cmd_timeouts": sum(r.get("cmd_timeouts", 0) for r in records)}


def format_summary(s: dict, humans: int, policy: str, beta: float) -> str:
    if not s.get("episodes"):
        return "no episode finished"

    def f(x, fmt):
        return "-" if x is None else format(x, fmt)

    head = f"{'N':>3} {'policy':<9} {'beta':>5} {'episodes':>8} {'success':>8} {'collision':>9} {'timeout':>8} " \
           f"{'time [s]':>8} {'beep freq':>9} {'min sep [m]':>11}"
    beta_s = f"{beta:.2f}" if policy == "l2b_sarl" else "-"
    row = f"{humans:>3} {policy:<9} {beta_s:>5} {s['episodes']:>8d} {s['success']:>8.3f} {s['collision']:>9.3f} " \
          f"{s['timeout']:>8.3f} {f(s['time'], '8.2f'):>8} {s['beep_frequency']:>9.4f} " \
          f"{f(s['min_separation'], '11.3f'):>11}"
    return head + "\n" + row


class _StopRequest:
    """SIGINT / SIGTERM handler that only records the signal; the launcher's loop checks it between spins. (An
    exception raised from the handler can land inside rclpy's C++ calls, where pybind11 turns it into an unrelated
    RuntimeError and a traceback.)"""

    def __init__(self):
        self.signum: int | None = None

    def __call__(self, signum, frame) -> None:
        self.signum = signum


def run(args) -> int:
    _check(args)
    from l2b_nav.learn.planner import ModelError

    try:
        model_path, env_cfg = model_env(args.policy, args.beta, args.model, args.kinematics)
    except ModelError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    import rclpy
    from rclpy.node import Node
    from rclpy.signals import SignalHandlerOptions
    from std_msgs.msg import String

    from l2b_nav.ros.crowd_sim_node import EPISODE_QOS

    log_dir = args.log_dir or Path(tempfile.mkdtemp(prefix="l2b_demo_"))
    log_dir.mkdir(parents=True, exist_ok=True)
    params = log_dir / "crowd_sim_params.yaml"
    world = {k: v for k, v in (("compliance", args.compliance), ("reaction", args.reaction)) if v is not None}
    params.write_text(yaml.safe_dump(crowd_sim_params(env_cfg, args.humans, args.mode, args.real_time_factor,
                                                      args.episodes, args.first_case, args.cmd_timeout, args.plots,
                                                      world)))
    site_args = []
    if args.site_memory:
        site_args = ["-p", "site_memory:=true"]
        if args.site_memory_file is not None:
            site_args += ["-p", f"site_memory_file:={args.site_memory_file.resolve()}"]
    if args.timeout is not None:
        limit = args.timeout
    elif args.mode == "lockstep":
        limit = 120.0 + args.episodes * env_cfg.time_limit * 2.0
    else:
        limit = 120.0 + args.episodes * (env_cfg.time_limit + 1.0) / args.real_time_factor * 1.5

    ctx = rclpy.Context()
    rclpy.init(context=ctx, signal_handler_options=SignalHandlerOptions.NO)
    records: list[dict] = []
    node = Node("l2b_demo", context=ctx)
    node.create_subscription(String, "crowd_sim/episode", lambda m: records.append(json.loads(m.data)),
                             EPISODE_QOS)
    from rclpy.executors import SingleThreadedExecutor
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    # Explicit handlers: a launcher started from a non-interactive shell in the background inherits
    # SIGINT as ignored, and Python then never raises KeyboardInterrupt.
    stop = _StopRequest()
    old_term = signal.signal(signal.SIGTERM, stop)
    old_int = signal.signal(signal.SIGINT, stop)
    children: list[Child] = []
    rc = 0
    t0 = time.monotonic()
    printed = 0
    print(f"demo: {args.policy} beta={args.beta:g} {env_cfg.kinematics} N={args.humans} {args.episodes} episode(s) "
          f"{args.mode}"
          + (f" real_time_factor={args.real_time_factor:g}" if args.mode == "realtime" else "")
          + "".join(f" {k}={v}" for k, v in world.items()) + (" site_memory" if args.site_memory else "")
          + f"; model {model_path}; logs {log_dir}", flush=True)
    try:
        children.append(Child("crowd_sim", node_argv("l2b_nav.ros.crowd_sim_node", ["--params-file", str(params)]),
                              log_dir, args.verbose))
        children.append(Child("policy", node_argv("l2b_nav.ros.policy_node", [
            "-p", f"policy:={args.policy}", "-p", f"beta:={float(args.beta)!r}", "-p", f"model_path:={model_path}",
            "-p", f"num_threads:={args.num_threads}", "-p", f"stall_window:={float(args.stall_window)!r}",
            "-p", f"goal_tiebreak:={float(args.goal_tiebreak)!r}", *robot_args(env_cfg), *site_args,
            "-p", "use_sim_time:=true"]), log_dir, args.verbose))
        while len(records) < args.episodes:
            executor.spin_once(timeout_sec=0.1)
            if stop.signum is not None:  # before the children's exit codes: a terminal's Ctrl-C reaches them too
                break
            while printed < len(records):
                print(format_episode(records[printed], args.episodes), flush=True)
                printed += 1
            dead = [c for c in children if c.poll() is not None]
            if dead:
                for c in dead:
                    print(f"error: {c.name} (pid {c.pid}) exited with status {c.poll()} before the episodes "
                          f"were done; last lines of {c.log_path}:\n{c.tail()}", file=sys.stderr)
                rc = 1
                break
            if time.monotonic() - t0 > limit:
                print(f"error: wall-clock limit of {limit:.0f} s reached after {len(records)} episode(s); "
                      f"logs in {log_dir}", file=sys.stderr)
                rc = 3
                break
    except KeyboardInterrupt:
        stop.signum = signal.SIGINT
    finally:
        if stop.signum is not None:
            print("interrupted: stopping the nodes", file=sys.stderr)
            rc = 130
        signal.signal(signal.SIGTERM, old_term)
        signal.signal(signal.SIGINT, old_int)
        codes = {c.name: c.stop() for c in children}
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    wall = time.monotonic() - t0
    for name, code in codes.items():
        if code not in (0, None) and rc == 0:
            print(f"error: {name} exited with status {code}; last lines of its log:\n"
                  f"{next(c for c in children if c.name == name).tail()}", file=sys.stderr)
            rc = 1
    while printed < len(records):
        print(format_episode(records[printed], args.episodes))
        printed += 1
    records = records[:args.episodes]
    summary = summarise(records)
    print()
    print(format_summary(summary, args.humans, args.policy, args.beta))
    if summary.get("episodes"):
        print(f"{summary['sim_time']:.1f} simulated s in {wall:.1f} wall s "
              f"({summary['sim_time'] / wall:.1f}x, start-up included)")
    site = last_site_line(children) if args.site_memory and not args.verbose else None  # verbose: no log file
    if site:
        print(site)
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"policy": args.policy, "beta": args.beta, "humans": args.humans,
                                         "mode": args.mode, "model": str(model_path), "episodes": records,
                                         "summary": summary, "child_exit_codes": codes, "world": world,
                                         "site_memory": args.site_memory, "site": site}, indent=2) + "\n")
    if args.plots is not None and summary.get("episodes"):
        print(f"trajectory figures in {args.plots}")
    return rc


def last_site_line(children: list[Child]) -> str | None:
    """The policy node's last ``site: <verdict> (...)`` log line (``site_memory``), from its log file."""
    policy = next((c for c in children if c.name == "policy"), None)
    if policy is None:
        return None
    try:
        lines = policy.log_path.read_text(errors="replace").splitlines()
    except OSError:
        return None
    found = [line[line.index("site: "):] for line in lines if "]: site: " in line]
    return found[-1] if found else None


def main(args: argparse.Namespace) -> int:
    return run(args)


if __name__ == "__main__":  # pragma: no cover
    parser = argparse.ArgumentParser(prog="python -m l2b_nav.ros.launcher", description=__doc__)
    add_arguments(parser)
    sys.exit(main(parser.parse_args()))

