"""The policy node's decision counts and latency statistics (no ROS in here).

What ``bench ros`` and the node's periodic log line read:

- decision latency: per published decision, from the moment the node held the complete observation (the
  callback that completed it, or the control tick) to the publication;
- with the rate trigger on wall time, per control tick: how late its callback began after the tick's scheduled
  time (``tick_late``), and from that scheduled time to the publication (``tick_to_publish``);
- the counts of decisions, beeps, stops and of the prewarm calls before the ticks (and of those that failed).
"""
from __future__ import annotations

from collections import deque

import numpy as np

WINDOW = 10_000  # the latest this many samples make the percentiles


class DecisionStats:
    """Counts and the latest :data:`WINDOW` latencies [s] of one policy node."""

    def __init__(self, window: int = WINDOW):
        self.latencies: deque[float] = deque(maxlen=window)  # observation complete -> published
        self.tick_lateness: deque[float] = deque(maxlen=window)  # scheduled tick -> its callback
        self.tick_to_publish: deque[float] = deque(maxlen=window)  # scheduled tick -> published
        self.decisions = self.stops = self.beeps = 0
        self.prewarms = self.prewarm_failures = 0
        self.next_tick_ns: int | None = None  # rate trigger on wall time: when the next tick is due

    # -- counting -----------------------------------------------------------------------------------
    def decided(self, seconds: float, beep: bool) -> None:
        """A decision went out ``seconds`` after its observation was complete."""
        self.latencies.append(seconds)
        self.decisions += 1
        self.beeps += int(beep)

    def stopped(self) -> None:
        """A stop (and no beep) went out instead of a decision."""
        self.stops += 1

    def prewarmed(self, ok: bool) -> None:
        if ok:
            self.prewarms += 1
        else:
            self.prewarm_failures += 1

    # -- control ticks ------------------------------------------------------------------------------
    def tick_late(self, now_ns: int, sim_time: bool) -> float | None:
        """How late [s] a tick beginning at ``now_ns`` is after its scheduled time; None on simulated time (it runs
        at another rate) or when no tick was scheduled (the first one, or the first after a clock or trigger
        switch)."""
        if self.next_tick_ns is None or sim_time:
            return None
        return max(0, now_ns - self.next_tick_ns) * 1e-9

    def schedule_tick(self, now_ns: int, until_ns: int | None, sim_time: bool) -> None:
        """The next tick is due ``until_ns`` after ``now_ns`` (None: unknown)."""
        self.next_tick_ns = None if until_ns is None or sim_time else now_ns + until_ns

    def forget_tick(self) -> None:
        """Measure lateness again from the next scheduled tick on."""
        self.next_tick_ns = None

    def tick_done(self, late: float | None, decisions_before: int) -> None:
        """After a tick that began ``late`` s after its scheduled time: when it published a decision (the count grew
        from ``decisions_before``), record the lateness and the scheduled-tick-to-publication time."""
        if late is not None and self.decisions > decisions_before and self.latencies:
            self.tick_lateness.append(late)
            self.tick_to_publish.append(late + self.latencies[-1])

    # -- reports ------------------------------------------------------------------------------------
    def stats(self) -> dict:
        """``decisions`` (in the window) and, with any, ``p50_ms``, ``p99_ms``, ``max_ms``; with ticks measured,
        ``tick_late_p50_ms`` / ``_p99_ms``, ``tick_to_publish_p50_ms`` / ``_p99_ms``, ``prewarms``,
        ``prewarm_failures`` (the keys ``bench ros`` reads)."""
        lat = np.array(self.latencies) * 1e3
        if lat.size == 0:
            return {"decisions": 0}
        out = {"decisions": int(lat.size), "p50_ms": float(np.percentile(lat, 50)),
               "p99_ms": float(np.percentile(lat, 99)), "max_ms": float(lat.max())}
        if self.tick_lateness:
            for key, values in (("tick_late", self.tick_lateness), ("tick_to_publish", self.tick_to_publish)):
                ms = np.array(values) * 1e3
                out.update({f"{key}_p{q}_ms": float(np.percentile(ms, q)) for q in (50, 99)})
            out.update(prewarms=self.prewarms, prewarm_failures=self.prewarm_failures)
        return out

    def line(self) -> str | None:
        """The node's periodic log line (None before the first decision)."""
        s = self.stats()
        if not s["decisions"]:
            return None
        return (f"decision latency p50 {s['p50_ms']:.2f} ms, p99 {s['p99_ms']:.2f} ms over the last "
                f"{s['decisions']} decisions ({self.decisions} decisions, {self.beeps} beeps, {self.stops} stops "
                "in total)")
