"""``eval`` with no flags judges the robot the policy node deploys: its per-case outcomes equal those of the
policy node driving crowd_sim in lockstep (``demo``, the node's defaults) on the same cases."""
from __future__ import annotations

import json
import subprocess
import sys

from .ros_util import REPO, env_with_repo  # fails (never skips) without rclpy


def test_eval_without_flags_gives_the_policy_nodes_outcomes(tmp_path):
    first, cases = 60, 6
    demo_json, eval_json = tmp_path / "demo.json", tmp_path / "eval.json"
    demo = subprocess.run([sys.executable, "-m", "l2b_nav", "demo", "--humans", "15", "--episodes", str(cases),
                           "--first-case", str(first), "--json", str(demo_json), "--log-dir", str(tmp_path / "logs"),
                           "--cmd-timeout", "20", "--timeout", "240"],
                          capture_output=True, text=True, env=env_with_repo(), cwd=REPO, timeout=300)
    assert demo.returncode == 0, demo.stdout + demo.stderr
    ev = subprocess.run([sys.executable, "-m", "l2b_nav", "eval", "--policy", "l2b_sarl", "--humans", "15",
                         "--cases", str(cases), "--first-case", str(first), "--workers", "1", "--json", str(eval_json)],
                        capture_output=True, text=True, env=env_with_repo(), cwd=REPO, timeout=300)
    assert ev.returncode == 0, ev.stdout + ev.stderr
    episodes = json.loads(demo_json.read_text())["episodes"]
    table = json.loads(eval_json.read_text())
    assert [e["case"] for e in episodes] == list(range(first, first + cases))
    assert (table["stall_window"], table["goal_tiebreak"]) == (2.0, 0.01)  # the node's guards, unasked
    assert [e["result"] for e in episodes] == table["15"]["outcomes"]
    succ = [e["time"] for e in episodes if e["result"] == "success"]
    assert abs(sum(succ) / len(succ) - table["15"]["time"]) < 1e-6
