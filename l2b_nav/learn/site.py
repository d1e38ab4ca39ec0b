"""What a robot learns about its site over many episodes: does this crowd obey beeps?

Within one episode the robot learns too late whether beeps work (docs/results.md): the beep reaches
r_b = 1 m, so the first responses are seen in the crowd, 4.8-6.6 s into a 9-13 s crossing. A robot that works
at one site meets the same kind of crowd goal after goal. :class:`SiteMemory` keeps, over the last ``window``
pedestrians it observed (``learn.response``), whether each was *responsive*: a mean observed response of at
least ``handover.REFUTE``. The site is

- **trusted** once the 95 % Wilson lower bound of the responsive share is at least ``trust``: with 0.95 about
  75 responsive pedestrians in a row, the robot then starts every episode with the beep-trusting planner;
- **distrusted** once the upper bound is below ``trust``: the robust planner alone;
- **unknown** otherwise: the robust planner decides and hands over to the trusting one (with the response
  tracker) within the episode once two pedestrians were seen to respond (``Handover``): the robot beeps only
  where the robust planner would (:func:`site_handover`, the robot docs/results.md measures).

The robot keeps scoring the responses to its beeps in every state, so a site that changes changes its verdict
(a window of 250 pedestrians forgets the oldest). :meth:`SiteMemory.save` and :meth:`SiteMemory.load` keep the
memory in a small JSON file, so a robot that restarts at its site does not judge it again (the policy node's
``site_memory_file``).
"""
from __future__ import annotations

import json
import os
from collections import deque
from collections.abc import Iterable
from pathlib import Path

from ..sim.metrics import wilson
from .handover import REFUTE, Handover

#: the responsive share a site must be shown to exceed (Wilson lower bound) before beeps are trusted
SITE_TRUST = 0.95
#: pedestrians remembered (the newest)
SITE_WINDOW = 250
VERDICTS = ("trusted", "distrusted", "unknown")
#: the ``format`` key of a saved site memory
FILE_FORMAT = "l2b_nav.site_memory/1"


def check_site(trust, window) -> tuple[float, int]:
    """``trust`` in (0, 1), ``window`` an integer >= 1."""
    if isinstance(trust, bool) or not isinstance(trust, (int, float)) or not 0.0 < float(trust) < 1.0:
        raise ValueError(f"site_trust={trust!r} is invalid: expected a number in (0, 1), e.g. {SITE_TRUST}")
    if isinstance(window, bool) or not isinstance(window, int) or window < 1:
        raise ValueError(f"site_window={window!r} is invalid: expected an integer >= 1 (pedestrians remembered, "
                         f"e.g. {SITE_WINDOW})")
    return float(trust), window


def site_handover(robust, trusting, site: SiteMemory) -> Handover:
    """The robot of a site memory (the policy node's ``site_memory``, ``robustness --site-memory``): the robust and
    the trusting planner behind one ``Handover`` with the site's memory, 2 answers."""
    return Handover(robust, trusting, site=site)


class SiteMemory:
    """The responsive / unresponsive verdicts of the site's last ``window`` observed pedestrians."""

    def __init__(self, trust: float = SITE_TRUST, window: int = SITE_WINDOW):
        self.trust, self.window = check_site(trust, window)
        self.frozen = False  # a frozen site keeps its verdict (an evaluation grid after the calibration)
        self._seen: deque[bool] = deque(maxlen=self.window)
        self.episodes = 0

    def remember(self, responses: Iterable[float]) -> None:
        """One episode's pedestrians: each one's mean observed response (``Handover.responses``)."""
        if self.frozen:
            return
        self._seen.extend(float(r) >= REFUTE for r in responses)
        self.episodes += 1

    @property
    def observed(self) -> int:
        return len(self._seen)

    @property
    def responsive(self) -> int:
        return sum(self._seen)

    def bounds(self) -> tuple[float, float]:
        """95 % Wilson interval of the responsive share ((0, 1) before any pedestrian is observed)."""
        if not self._seen:
            return 0.0, 1.0
        lo, hi = wilson(self.responsive / self.observed, self.observed)
        return lo, hi

    def verdict(self) -> str:
        """``trusted``, ``distrusted`` or ``unknown`` (module docstring)."""
        lo, hi = self.bounds()
        return "trusted" if lo >= self.trust else "distrusted" if hi < self.trust else "unknown"

    def summary(self) -> dict:
        lo, hi = self.bounds()
        return {"verdict": self.verdict(), "episodes": self.episodes, "observed": self.observed,
                "responsive": self.responsive, "share_ci95": [lo, hi], "trust": self.trust, "window": self.window}

    def to_dict(self) -> dict:
        """What :meth:`save` writes: the verdicts oldest first ('1' responsive, '0' not) and the goals counted."""
        return {"format": FILE_FORMAT, **self.summary(), "verdicts": "".join("1" if r else "0" for r in self._seen)}

    def save(self, path: str | os.PathLike) -> None:
        """Write the memory to ``path`` atomically (a crash leaves the old file or the new one, never half)."""
        path = Path(path)
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        try:
            tmp.write_text(json.dumps(self.to_dict(), indent=1) + "\n")
            os.replace(tmp, path)
        finally:
            tmp.unlink(missing_ok=True)

    @classmethod
    def load(cls, path: str | os.PathLike, trust: float = SITE_TRUST, window: int = SITE_WINDOW) -> SiteMemory:
        """A memory saved by :meth:`save`, judged with ``trust`` and keeping the newest ``window`` of its verdicts
        (the file's own trust and window are what it was judged with then). A file that is not one gives a
        one-line ``ValueError`` naming it and the fix."""
        site = cls(trust, window)
        fix = "delete it to judge the site afresh, or name another file"
        try:
            data = json.loads(Path(path).read_text())
        except OSError as exc:
            raise ValueError(f"site memory file {str(path)!r} cannot be read ({exc.strerror or exc}): {fix}") from None
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise ValueError(f"site memory file {str(path)!r} is not JSON ({exc}): {fix}") from None
        if not isinstance(data, dict) or data.get("format") != FILE_FORMAT:
            raise ValueError(f"site memory file {str(path)!r} is not a site memory (expected format "
                             f"{FILE_FORMAT!r}): {fix}")
        flags, episodes = data.get("verdicts"), data.get("episodes")
        if not isinstance(flags, str) or set(flags) - {"0", "1"} or isinstance(episodes, bool) \
                or not isinstance(episodes, int) or episodes < 0:
            raise ValueError(f"site memory file {str(path)!r} is corrupt (verdicts must be a string of 0 and 1, "
                             f"episodes an integer >= 0): {fix}")
        site._seen.extend(c == "1" for c in flags)
        site.episodes = episodes
        return site
