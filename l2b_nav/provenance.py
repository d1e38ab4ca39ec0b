"""What names a model file in every table: its sha256 (no ROS, no torch, no Ray)."""
from __future__ import annotations

import hashlib
from pathlib import Path


def file_sha256(path) -> str | None:
    """sha256 of a file, read in 1 MiB blocks (None when there is no file)."""
    path = Path(path)
    if not path.is_file():
        return None
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()
