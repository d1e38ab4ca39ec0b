"""colcon build into a temporary folder; the installed executables start, talk and stop cleanly."""
from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

from .ros_util import REPO, read_until, stop  # fails (never skips) without rclpy

COLCON = shutil.which("colcon", path=str(Path(sys.executable).parent)) or shutil.which("colcon")


def test_colcon_build_and_installed_executables(tmp_path):
    assert COLCON is not None, "colcon is not installed: run `make venv` (colcon-common-extensions); never skipped"
    from l2b_nav.learn.planner import Planner

    build = subprocess.run([COLCON, "--log-base", str(tmp_path / "log"), "build", "--base-paths", str(REPO),
                            "--build-base", str(tmp_path / "build"), "--install-base", str(tmp_path / "install")],
                           cwd=tmp_path, capture_output=True, text=True, timeout=240)
    assert build.returncode == 0, build.stdout + build.stderr
    inst = tmp_path / "install"
    share = inst / "l2b_nav" / "share"
    for path in (inst / "l2b_nav/lib/l2b_nav/crowd_sim", inst / "l2b_nav/lib/l2b_nav/policy",
                 share / "ament_index/resource_index/packages/l2b_nav", share / "l2b_nav/package.xml",
                 share / "l2b_nav/config/crowd_sim.yaml", share / "l2b_nav/config/policy.yaml",
                 share / "l2b_nav/config/env.yaml", inst / "setup.bash"):
        assert path.exists(), path
    model = Planner.untrained("l2b_sarl").save(tmp_path / "model.pt")
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "AMENT_PREFIX_PATH")}
    lib = inst / "l2b_nav" / "lib" / "l2b_nav"

    def run(exe, *ros_args):
        cmd = f'source "{inst}/setup.bash" && exec "{lib / exe}" --ros-args ' + " ".join(ros_args)
        return subprocess.Popen(["bash", "-c", cmd], cwd=tmp_path, env=env, stdout=subprocess.PIPE,
                                stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, start_new_session=True)

    # installed crowd_sim reads its defaults from share/l2b_nav/config/crowd_sim.yaml (ament index)
    sim = run("crowd_sim", "-p", "num_humans:=3", "-p", "episodes:=1")
    pol = run("policy", "-p", f"model_path:={model}")  # as on the card: follows /clock on its own
    try:
        out_sim = read_until(sim, "finished 1 episode", 90)
        out_pol = read_until(pol, "policy=l2b_sarl", 30)
    finally:
        rc_pol, tail_pol = stop(pol, signal.SIGINT)
        rc_sim, tail_sim = stop(sim, signal.SIGTERM)
    assert "episode 0 case 0" in out_sim
    assert str(inst) in subprocess.run(["bash", "-c", f'source "{inst}/setup.bash" && python -c '
                                        '"import l2b_nav.ros.params as p; print(p.find_config(\'crowd_sim.yaml\'))"'],
                                       cwd=tmp_path, env={**env, "PATH": f"{Path(sys.executable).parent}:"
                                                          f"{env.get('PATH', '')}"},
                                       capture_output=True, text=True).stdout
    for rc, out in ((rc_pol, out_pol + tail_pol), (rc_sim, out_sim + tail_sim)):
        assert rc == 0 and "Traceback" not in out, out
