"""Test isolation for the ROS tests (harmless for the others: it only sets environment variables).

Every pytest process gets its own ROS domain (so parallel runs and other sessions on the machine do
not talk to each other), discovery is limited to this host, and ROS logs go to a temporary folder.
Child processes started by the tests inherit these variables.
"""
from __future__ import annotations

import os
import tempfile

os.environ["ROS_DOMAIN_ID"] = str(1 + os.getpid() % 100)  # 1..100: safe from Linux ephemeral ports
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("ROS_LOG_DIR", tempfile.mkdtemp(prefix="l2b_roslog_"))
