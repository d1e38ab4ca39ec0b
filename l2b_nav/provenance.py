"""What names a model file and the code in every table: its sha256 and the commit (no ROS, no torch, no Ray)."""
from __future__ import annotations

import functools
import hashlib
import subprocess
from pathlib import Path

from . import PACKAGE_DIR

REPO = PACKAGE_DIR.parent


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


def files_by_sha256(folder, pattern: str = "*.pt") -> dict[str, Path]:
    """sha256 -> file of ``folder`` matching ``pattern`` (e.g. the bundled models), hashed once per state of the
    folder (names, sizes, mtimes)."""
    folder = Path(folder).resolve()
    listing = tuple((p.name, st.st_size, st.st_mtime_ns) for p in sorted(folder.glob(pattern)) for st in [p.stat()])
    return _hashed(folder, listing)


@functools.lru_cache(maxsize=4)
def _hashed(folder: Path, listing: tuple) -> dict[str, Path]:
    return {file_sha256(folder / name): folder / name for name, _, _ in listing}


def git_commit() -> str:
    """HEAD of the checkout this package runs from, ``-dirty`` when code or config differ from it
    (bundled model files being replaced do not count); ``unknown`` outside a git checkout."""
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=REPO, capture_output=True, text=True, timeout=5)
        dirty = subprocess.run(["git", "status", "--porcelain", "--", "l2b_nav", "config", ":!l2b_nav/models"],
                               cwd=REPO, capture_output=True, text=True, timeout=5).stdout.strip()
        return out.stdout.strip() + ("-dirty" if dirty else "") if out.returncode == 0 else "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"
