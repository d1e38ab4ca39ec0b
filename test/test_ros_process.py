"""Node processes: clean shutdown on SIGINT / SIGTERM, clear one-line errors, and the demo launcher.

The launcher test runs 10 lockstep episodes at N = 10 over ROS and checks each against the offline
evaluator (``l2b_nav.eval.runner.run_case``) for the same model, case and parameters.
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys

import pytest

from .ros_util import REPO, env_with_repo, read_until, start_node, stop  # fails (never skips) without rclpy


def assert_clean(rc, out, what):
    assert rc == 0, f"{what}: exit {rc}\n{out}"
    assert "Traceback" not in out, f"{what}: traceback\n{out}"


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_nodes_shut_down_cleanly(sig, model):
    sim = start_node("l2b_nav.ros.crowd_sim_node", ["-p", "num_humans:=5", "-p", "cmd_timeout:=0.5"])
    # as on the card: no use_sim_time (the policy follows crowd_sim's /clock)
    pol = start_node("l2b_nav.ros.policy_node", ["-p", f"model_path:={model}", "-p", "latency_report_period:=0.5"])
    try:
        read_until(sim, "episode 0 case 0", 60)  # both running and talking
        out = read_until(pol, "decision latency", 30)
        assert "following /clock" in out and "stale" not in out, out
    finally:
        rc_pol, out_pol = stop(pol, sig)
        rc_sim, out_sim = stop(sim, sig)
    assert_clean(rc_pol, out_pol, "policy")
    assert_clean(rc_sim, out_sim, "crowd_sim")


def test_integer_beta_is_rejected_with_one_line():
    proc = start_node("l2b_nav.ros.policy_node", ["-p", "beta:=1"])
    out, _ = proc.communicate(timeout=60)
    out = out.decode()
    assert proc.returncode == 2, out
    assert "Traceback" not in out and "beta=1 has the wrong type" in out and "1.0" in out
    assert len([line for line in out.splitlines() if line.strip()]) == 1, out


@pytest.mark.parametrize("args, line", [
    (["-p", "kinematics:=diff_drive"], "kinematics='diff_drive' is invalid: expected one of 'holonomic', 'unicycle'"),
    (["-p", "accel_max:=-1.0"], "accel_max=-1.0 is out of range"),
    (["-p", "robot_radius:=0.5"], "does not cover this robot: robot_radius=0.5 m, but it was trained for 0.3 m"),
    (["-p", "accel_max:=2.0"], "accel_max=2, but it was trained without that limit"),
])
def test_bad_robot_profile_is_refused_with_one_line(args, line):
    """Nothing moves: the node exits with status 2 and one line before it publishes any command."""
    proc = start_node("l2b_nav.ros.policy_node", args)
    out, _ = proc.communicate(timeout=60)
    out = out.decode()
    assert proc.returncode == 2, out
    lines = [x for x in out.splitlines() if x.strip()]
    assert len(lines) == 1 and line in lines[0] and "Traceback" not in out, out


def test_out_of_range_crowd_sim_parameter_is_rejected():
    proc = start_node("l2b_nav.ros.crowd_sim_node", ["-p", "num_humans:=77"])
    out, _ = proc.communicate(timeout=60)
    out = out.decode()
    assert proc.returncode == 2 and "Traceback" not in out and "num_humans" in out, out


@pytest.mark.parametrize("kind", ["missing", "corrupt"])
def test_bad_model_exits_with_path_and_train_command(tmp_path, kind):
    missing = tmp_path / "model.pt"
    if kind == "corrupt":
        missing.write_bytes(b"\x00garbage")
    proc = start_node("l2b_nav.ros.policy_node", ["-p", f"model_path:={missing}"])
    out, _ = proc.communicate(timeout=60)
    out = out.decode()
    assert proc.returncode == 1, out
    lines = [line for line in out.splitlines() if line.strip()]
    assert len(lines) == 1 and str(missing) in lines[0] and "python -m l2b_nav train" in lines[0], out


def test_launcher_lockstep_equals_offline_evaluator(tmp_path, model):
    from l2b_nav.eval.runner import run_case
    from l2b_nav.learn.planner import load_planner
    from l2b_nav.learn.progress import DEPLOYED_TIEBREAK, DEPLOYED_WINDOW

    out_json = tmp_path / "demo.json"
    first = 40
    proc = subprocess.run([sys.executable, "-m", "l2b_nav", "demo", "--humans", "10", "--episodes", "10",
                           "--first-case", str(first), "--model", str(model), "--json", str(out_json),
                           "--log-dir", str(tmp_path / "logs"), "--cmd-timeout", "20", "--timeout", "240"],
                          capture_output=True, text=True, env=env_with_repo(), cwd=REPO, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "success" in proc.stdout and "episode  10/10" in proc.stdout
    data = json.loads(out_json.read_text())
    assert data["child_exit_codes"] == {"crowd_sim": 0, "policy": 0}
    eps = data["episodes"]
    assert [e["case"] for e in eps] == list(range(first, first + 10))
    # the demo's policy node runs with its defaults (stall_window 2.0, goal_tiebreak 0.01); the evaluator has them
    # asked for
    planner = load_planner(policy="l2b_sarl", model_path=model, num_threads=1, stall_window=DEPLOYED_WINDOW,
                           goal_tiebreak=DEPLOYED_TIEBREAK)
    cfg = planner.env_cfg.replace(num_humans=10)
    for e in eps:
        m = run_case(planner, cfg, e["case"]).metrics
        assert e["cmd_timeouts"] == 0
        assert (e["result"], e["steps"], e["beeps"]) == (m.outcome, m.steps, m.beeps), e
        assert e["time"] == pytest.approx(m.time) and e["path_length"] == pytest.approx(m.path_length, abs=1e-5)


def test_launcher_unicycle_lockstep_equals_offline_evaluator(tmp_path):
    """A differential-drive model (the unicycle recipe's robot: omega_max 2 rad/s, accel_max 2 m/s^2; an untrained
    network, as only the plumbing is under test): the launcher states the model's robot, crowd_sim runs the
    differential drive, the node feeds the odometry's heading and turn rate back, and each episode equals the
    offline evaluator's step for step."""
    from l2b_nav.eval.runner import run_case
    from l2b_nav.learn.planner import Planner, load_planner
    from l2b_nav.learn.profile import profile_of
    from l2b_nav.sim.config import EnvConfig

    cfg = EnvConfig(kinematics="unicycle", omega_max=2.0, accel_max=2.0)
    net = Planner.untrained("l2b_sarl", cfg, seed=3)
    model = net.save(tmp_path / "unicycle.pt", meta={"profile": profile_of(net.env_cfg)})
    out_json = tmp_path / "demo.json"
    proc = subprocess.run([sys.executable, "-m", "l2b_nav", "demo", "--humans", "5", "--episodes", "2",
                           "--first-case", "3", "--model", str(model), "--json", str(out_json),
                           "--log-dir", str(tmp_path / "logs"), "--cmd-timeout", "20", "--timeout", "240"],
                          capture_output=True, text=True, env=env_with_repo(), cwd=REPO, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "unicycle N=5" in proc.stdout
    policy_log = (tmp_path / "logs" / "policy.log").read_text()
    assert "robot: unicycle r=0.3 m v_pref=1 m/s omega_max=2 accel_max=2" in policy_log, policy_log
    eps = json.loads(out_json.read_text())["episodes"]
    planner = load_planner(policy="l2b_sarl", model_path=model, num_threads=1)  # the node's guards: its defaults
    for e in eps:
        m = run_case(planner, planner.env_cfg.replace(num_humans=5), e["case"]).metrics
        assert e["cmd_timeouts"] == 0
        assert (e["result"], e["steps"], e["beeps"]) == (m.outcome, m.steps, m.beeps), e
        assert e["time"] == pytest.approx(m.time) and e["path_length"] == pytest.approx(m.path_length, abs=1e-5)


def test_launcher_passes_the_freezing_robot_guard(tmp_path):
    """Test case 43 at N = 5, where the bundled beta = 0.2 model stops beside a pedestrian who stands still
    (test_learn_progress): over ROS with --stall-window 2 (and the goal tie-break off) it arrives, step for step as
    the guarded offline evaluator."""
    from l2b_nav.eval.runner import run_case
    from l2b_nav.learn.planner import bundled_model_path, load_planner

    out_json = tmp_path / "demo.json"
    proc = subprocess.run([sys.executable, "-m", "l2b_nav", "demo", "--humans", "5", "--episodes", "1",
                           "--first-case", "43", "--model", str(bundled_model_path("l2b_sarl", 0.2)),
                           "--stall-window", "2", "--goal-tiebreak", "0", "--json", str(out_json),
                           "--log-dir", str(tmp_path / "logs"), "--cmd-timeout", "20", "--timeout", "180"],
                          capture_output=True, text=True, env=env_with_repo(), cwd=REPO, timeout=240)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    (e,) = json.loads(out_json.read_text())["episodes"]
    planner = load_planner("l2b_sarl", 0.2, num_threads=1, stall_window=2.0, goal_tiebreak=0.0)  # as the demo ran
    m = run_case(planner, planner.env_cfg.replace(num_humans=5), 43).metrics
    assert e["result"] == m.outcome == "success"
    assert (e["steps"], e["beeps"], e["cmd_timeouts"]) == (m.steps, m.beeps, 0)


def test_launcher_site_memory_judges_the_crowd_and_keeps_its_file(tmp_path):
    """demo --site-memory --compliance 0: the policy node remembers that nobody obeys beeps, the demo prints the
    site's last verdict and the file keeps it."""
    out_json, site_file = tmp_path / "demo.json", tmp_path / "site.json"
    proc = subprocess.run([sys.executable, "-m", "l2b_nav", "demo", "--humans", "10", "--episodes", "3",
                           "--compliance", "0.0", "--site-memory", "--site-memory-file", str(site_file),
                           "--json", str(out_json), "--log-dir", str(tmp_path / "logs"), "--timeout", "180"],
                          capture_output=True, text=True, env=env_with_repo(), cwd=REPO, timeout=240)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "compliance=0.0 site_memory" in proc.stdout and "\nsite: distrusted (0 of " in proc.stdout
    data = json.loads(out_json.read_text())
    assert data["world"] == {"compliance": 0.0} and data["site"].startswith("site: distrusted")
    saved = json.loads(site_file.read_text())
    assert saved["verdict"] == "distrusted" and saved["responsive"] == 0 and saved["episodes"] >= 2


def test_launcher_bad_argument_is_one_line(model):
    proc = subprocess.run([sys.executable, "-m", "l2b_nav", "demo", "--humans", "60", "--model", str(model)],
                          capture_output=True, text=True, env=env_with_repo(), cwd=REPO, timeout=120)
    assert proc.returncode == 2 and "--humans=60" in proc.stderr and "Traceback" not in proc.stderr
    proc = subprocess.run([sys.executable, "-m", "l2b_nav", "demo", "--stall-window", "-1", "--model", str(model)],
                          capture_output=True, text=True, env=env_with_repo(), cwd=REPO, timeout=120)
    assert proc.returncode == 2 and "--stall-window=-1.0" in proc.stderr and "Traceback" not in proc.stderr
    proc = subprocess.run([sys.executable, "-m", "l2b_nav", "demo", "--goal-tiebreak", "2", "--model", str(model)],
                          capture_output=True, text=True, env=env_with_repo(), cwd=REPO, timeout=120)
    assert proc.returncode == 2 and "--goal-tiebreak=2.0 is invalid" in proc.stderr and "Traceback" not in proc.stderr
    for argv, message in ((["--site-memory-file", "s.json"], "--site-memory-file=s.json is invalid without"),
                          (["--site-memory", "--policy", "sarl"], "--site-memory is invalid with --policy=sarl"),
                          (["--site-probe"], "unrecognized arguments: --site-probe"),  # removed
                          (["--rtf", "2"], "unrecognized arguments: --rtf"),  # now --real-time-factor
                          (["--real-time-factor", "0"], "--real-time-factor=0.0 is invalid"),
                          (["--num-threads", "0"], "--num-threads=0 is invalid"),
                          (["--compliance", "1.5"], "--compliance=1.5 is invalid")):
        proc = subprocess.run([sys.executable, "-m", "l2b_nav", "demo", *argv, "--model", str(model)],
                              capture_output=True, text=True, env=env_with_repo(), cwd=REPO, timeout=120)
        assert proc.returncode == 2 and message in proc.stderr and "Traceback" not in proc.stderr, proc.stderr


def test_launcher_exits_non_zero_when_a_child_dies(tmp_path, model):
    from pathlib import Path

    launcher = subprocess.Popen([sys.executable, "-m", "l2b_nav", "demo", "--humans", "5", "--episodes", "1000",
                                 "--model", str(model), "--log-dir", str(tmp_path), "--plots", str(tmp_path / "plots")],
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env=env_with_repo(), cwd=REPO,
                                start_new_session=True)
    try:
        read_until(launcher, "episode   1/1000", 90)
        assert list((tmp_path / "plots").glob("episode_0000_case_0.png"))  # written before the record
        children = Path(f"/proc/{launcher.pid}/task/{launcher.pid}/children").read_text().split()
        policy = [int(c) for c in children if "policy_node" in Path(f"/proc/{c}/cmdline").read_text()]
        assert len(policy) == 1, children
        os.kill(policy[0], signal.SIGKILL)
        out, _ = launcher.communicate(timeout=60)
    finally:
        if launcher.poll() is None:
            launcher.kill()
    out = out.decode()
    assert launcher.returncode == 1, out
    assert "policy" in out and "exited with status -9" in out, out


def test_launcher_ctrl_c_stops_children(tmp_path, model):
    from pathlib import Path

    launcher = subprocess.Popen([sys.executable, "-m", "l2b_nav", "demo", "--humans", "5", "--episodes", "1000",
                                 "--model", str(model), "--log-dir", str(tmp_path)], stdout=subprocess.PIPE,
                                stderr=subprocess.STDOUT, env=env_with_repo(), cwd=REPO, start_new_session=True)
    try:
        read_until(launcher, "episode   1/1000", 90)
        children = [int(c) for c in Path(f"/proc/{launcher.pid}/task/{launcher.pid}/children").read_text().split()]
        assert len(children) == 2
        rc, out = stop(launcher, signal.SIGINT, timeout=60)
    finally:
        if launcher.poll() is None:
            launcher.kill()
        try:  # never leave the nodes behind, even when the test fails
            os.killpg(launcher.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    assert rc == 130 and "Traceback" not in out, out
    assert "interrupted" in out and "success" in out  # the summary of what ran is still printed
    for pid in children:
        assert not Path(f"/proc/{pid}").exists() or "Z" in Path(f"/proc/{pid}/stat").read_text().split()[2]
    for log in ("crowd_sim.log", "policy.log"):
        assert "Traceback" not in (tmp_path / log).read_text()
    assert os.path.exists(tmp_path / "crowd_sim_params.yaml")


def test_bench_ros_quick_runs(tmp_path, model):
    out = tmp_path / "bench.json"
    proc = subprocess.run([sys.executable, "-m", "l2b_nav.bench.ros", "--quick", "--repeats", "1", "--model",
                           str(model), "--json", str(out)], capture_output=True, text=True, env=env_with_repo(),
                          cwd=REPO, timeout=360)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    data = json.loads(out.read_text())
    assert data["latency_p99_ms"] >= data["latency_p50_ms"] > 0 and data["sim_s_per_wall_s"] > 1
    assert data["runs"][0]["cmd_timeouts"] == 0 and data["runs"][0]["decisions"] > 0
    off, off_params = data["guards_off"], {"stall_window": 0.0, "goal_tiebreak": 0.0}  # the same cases, the guard
    assert off["policy_params"] == off_params and off["runs"][0]["decisions"] > 0  # and the tie-break off
    assert off["p50_ratio_default_over_off"] > 0
    robot = data["robot"]  # the robot-like feed: rate trigger, one decision per control tick
    assert robot["latency_p99_ms"] >= robot["latency_p50_ms"] > 0 and robot["control_rate_hz"] == 4.0
    assert robot["runs"][0]["decisions"] > 0 and robot["cmd_vel_hz"] > 0
    off = robot["prewarm_off"]  # the same cases with prewarm 0: the baseline measured in the same run
    assert robot["prewarm_s"] == 0.005 and robot["runs"][0]["prewarms"] > 0 and off["runs"][0]["prewarms"] == 0
    assert off["runs"][0]["prewarm_s"] == 0.0 and off["runs"][0]["decisions"] > 0
    for r in (robot["runs"][0], off["runs"][0]):  # scheduled tick -> publication includes the tick's lateness
        assert r["tick_to_publish_p50_ms"] >= r["tick_late_p50_ms"] >= 0.0 and r["tick_to_publish_p50_ms"] > 0
    unguarded = robot["guards_off"]  # the robot feed's baseline without the guard and the tie-break
    assert unguarded["policy_params"] == off_params and unguarded["runs"][0]["decisions"] > 0
    pinned = robot["pinned"]  # the default again, the policy on a core of its own (this machine has >= 2)
    assert len(os.sched_getaffinity(0)) < 2 or pinned["runs"][0]["decisions"] > 0
    if pinned:
        run = pinned["runs"][0]
        assert run["policy_cpu"] == max(os.sched_getaffinity(0)) and run["policy_cpu"] not in run["children_cpus"]
        assert robot["runs"][0]["policy_cpu"] is None and run["policy_cpu"] in robot["runs"][0]["children_cpus"]
        assert pinned["latency_p99_ms"] >= pinned["latency_p50_ms"] > 0
    from l2b_nav.provenance import file_sha256

    assert data["model_sha256"] == file_sha256(model) and data["commit"]


def test_bench_ros_baseline_times_both_trees_on_the_same_model(tmp_path, model):
    """``bench ros --baseline TREE`` (here today's tree itself): both nodes' lockstep and robot-feed latencies from
    runs in their own processes, and the ratios baseline / today."""
    out = tmp_path / "bench.json"
    proc = subprocess.run([sys.executable, "-m", "l2b_nav", "bench", "ros", "--quick", "--repeats", "1", "--model",
                           str(model), "--baseline", str(REPO), "--json", str(out)], capture_output=True, text=True,
                          env=env_with_repo(), cwd=REPO, timeout=360)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    data = json.loads(out.read_text())
    from l2b_nav.provenance import file_sha256

    assert data["model_sha256"] == file_sha256(model) and data["baseline"]["commit"] == data["commit"]
    for side in (data, data["baseline"]):
        assert len(side["runs"]) == 1 and side["runs"][0]["lockstep"]["outcomes"]["success"] >= 0
        for mode in ("lockstep", "robot"):
            assert side[mode]["latency_p99_ms"] >= side[mode]["latency_p50_ms"] > 0
    assert all(r > 0 for r in data["baseline"]["p99_ratio_baseline_over_today"].values())
    assert "base/today" in proc.stdout


def test_bench_ros_match_compares_wall_time_with_the_offline_loop(tmp_path, model):
    """``bench ros --match --quick``: each case's outcome on wall time through ROS beside the offline robot loop's,
    and the count of matches is the rows' own."""
    out = tmp_path / "match.json"
    proc = subprocess.run([sys.executable, "-m", "l2b_nav", "bench", "ros", "--match", "--quick", "--model",
                           str(model), "--json", str(out)], capture_output=True, text=True, env=env_with_repo(),
                          cwd=REPO, timeout=360)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    data = json.loads(out.read_text())
    outcomes = {"success", "collision", "timeout"}
    assert [row["case"] for row in data["rows"]] == data["cases"] and len(data["cases"]) == 2
    assert all(row["ros"] in outcomes and row["offline"] in outcomes for row in data["rows"])
    assert data["matched"] == sum(row["ros"] == row["offline"] for row in data["rows"])
    assert data["offline_latency_s"] == 0.1 and "outcomes matched" in proc.stdout
