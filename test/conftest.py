"""Test isolation for the ROS tests (harmless for the others: it only sets environment variables).

Every pytest process gets its own ROS domain (so parallel runs and other sessions on the machine do
not talk to each other): the first of 1..100 that no other pytest process on this host holds (a lock
file per domain, held while this process lives). Discovery is limited to this host, and ROS logs go
to a temporary folder. Child processes started by the tests inherit these variables.
"""
from __future__ import annotations

import fcntl
import os
import tempfile
from pathlib import Path

import pytest

_LOCK_DIR = Path(tempfile.gettempdir()) / "l2b_nav_ros_domains"


def _claim_domain() -> tuple[int, object]:
    _LOCK_DIR.mkdir(exist_ok=True)
    start = os.getpid() % 100
    for k in range(100):
        domain = 1 + (start + k) % 100  # 1..100: safe from Linux ephemeral ports
        fh = open(_LOCK_DIR / f"{domain}.lock", "w")
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            fh.close()
            continue
        return domain, fh
    raise RuntimeError(f"all ROS domains 1..100 are held by other test processes ({_LOCK_DIR})")


_DOMAIN, _LOCK = _claim_domain()  # the lock is held as long as this module lives (the pytest process)
os.environ["ROS_DOMAIN_ID"] = str(_DOMAIN)
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("ROS_LOG_DIR", tempfile.mkdtemp(prefix="l2b_roslog_"))


@pytest.fixture(scope="session")
def model():
    """The model file of the ROS tests: $L2B_ROS_TEST_MODEL, else the bundled L2B-SARL beta=0.2.

    Never an untrained network in its place: without the bundled file the tests fail and say so."""
    from l2b_nav.learn.planner import bundled_model_path

    if os.environ.get("L2B_ROS_TEST_MODEL"):
        path = Path(os.environ["L2B_ROS_TEST_MODEL"])
        if not path.is_file():
            pytest.fail(f"L2B_ROS_TEST_MODEL={path} is not a file", pytrace=False)
        return path
    bundled = bundled_model_path("l2b_sarl", 0.2)
    if not bundled.is_file():
        pytest.fail(f"the bundled model {bundled} is missing (the ROS tests need a trained model; set "
                    "L2B_ROS_TEST_MODEL=PATH to use another)", pytrace=False)
    return bundled
