"""Helpers for the ROS tests: private contexts, deadline-based waiting, a model file, node processes."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from contextlib import contextmanager
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

try:  # the ROS tests never skip: without rclpy they fail, and say how to get it
    import rclpy  # noqa: F401
except ImportError as exc:
    raise ImportError(f"the ROS tests need rclpy and the Jazzy message packages ({exc}); run `make venv` "
                      "(they are never skipped)") from exc


def wait_for(predicate, timeout: float, spin=None, what: str = "condition"):
    """Spin (``spin(timeout_sec)``) or poll until ``predicate()`` is true; fail after ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout} s waiting for {what}")
        if spin is not None:
            spin(0.02)
        else:
            time.sleep(0.02)
    return True


@contextmanager
def ros_context():
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    try:
        yield ctx, ex
    finally:
        for node in list(ex.get_nodes()):
            ex.remove_node(node)
            node.destroy_node()
        ex.shutdown()
        rclpy.try_shutdown(context=ctx)


def spinner(ex):
    return lambda t: ex.spin_once(timeout_sec=t)


def env_with_repo() -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(REPO) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    return env


def start_node(module: str, ros_args: list[str], env: dict | None = None) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", module, "--ros-args", *ros_args], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, env=env or env_with_repo(),
                            start_new_session=True)


def read_until(proc: subprocess.Popen, needle: str, timeout: float) -> str:
    """Read the merged output of ``proc`` until a line contains ``needle`` (or fail)."""
    import selectors

    sel = selectors.DefaultSelector()
    sel.register(proc.stdout, selectors.EVENT_READ)
    out = b""
    deadline = time.monotonic() + timeout
    while needle.encode() not in out:
        left = deadline - time.monotonic()
        if left <= 0 or proc.poll() is not None and not sel.select(0):
            raise AssertionError(f"{needle!r} not seen within {timeout} s (rc={proc.poll()}):\n{out.decode()}")
        if sel.select(min(left, 0.2)):
            chunk = os.read(proc.stdout.fileno(), 65536)
            if not chunk and proc.poll() is not None:
                continue
            out += chunk
    return out.decode(errors="replace")


def stop(proc: subprocess.Popen, sig=signal.SIGINT, timeout: float = 20.0) -> tuple[int, str]:
    proc.send_signal(sig)
    try:
        out, _ = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, _ = proc.communicate()
        raise AssertionError(f"process did not exit within {timeout} s after {sig!r}:\n{out.decode()}") from None
    return proc.returncode, out.decode(errors="replace")
