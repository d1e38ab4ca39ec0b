"""l2b_nav.ros.latency: the counts and latencies the policy node logs and ``bench ros`` reads, without ROS."""
from __future__ import annotations

import pytest

from l2b_nav.ros.latency import DecisionStats


def test_no_decision_yet():
    s = DecisionStats()
    assert s.stats() == {"decisions": 0} and s.line() is None


def test_percentiles_counts_and_line():
    s = DecisionStats()
    for k in range(1, 101):  # 1 .. 100 ms
        s.decided(k * 1e-3, beep=k % 10 == 0)
    s.stopped()
    st = s.stats()
    assert st["decisions"] == 100 and set(st) == {"decisions", "p50_ms", "p99_ms", "max_ms"}  # no ticks measured
    assert st["p50_ms"] == pytest.approx(50.5) and st["p99_ms"] == pytest.approx(99.01) and st["max_ms"] == 100.0
    assert (s.decisions, s.beeps, s.stops) == (100, 10, 1)
    assert s.line() == ("decision latency p50 50.50 ms, p99 99.01 ms over the last 100 decisions (100 decisions, "
                        "10 beeps, 1 stops in total)")


def test_window_keeps_the_newest_and_totals_keep_counting():
    s = DecisionStats(window=3)
    for ms in (100, 1, 2, 3):
        s.decided(ms * 1e-3, beep=False)
    assert s.stats()["decisions"] == 3 and s.stats()["max_ms"] == 3.0 and s.decisions == 4


def test_tick_lateness_on_wall_time_only_and_only_for_ticks_that_published():
    s = DecisionStats()
    assert s.tick_late(10**9, sim_time=False) is None  # the first tick: none scheduled
    s.schedule_tick(10**9, 250_000_000, sim_time=False)  # due at 1.25 s
    late = s.tick_late(1_252_000_000, sim_time=False)
    assert late == pytest.approx(0.002)
    before = s.decisions
    s.decided(0.003, beep=False)
    s.tick_done(late, before)
    s.schedule_tick(1_255_000_000, 245_000_000, sim_time=False)  # due at 1.5 s
    assert s.tick_late(1_400_000_000, sim_time=False) == 0.0  # early: never negative
    s.tick_done(0.0, s.decisions)  # a tick that stopped the robot instead: not counted
    s.prewarmed(True)
    s.prewarmed(False)
    st = s.stats()
    assert st["tick_late_p50_ms"] == pytest.approx(2.0) and st["tick_to_publish_p50_ms"] == pytest.approx(5.0)
    assert st["tick_late_p99_ms"] == pytest.approx(2.0) and st["tick_to_publish_p99_ms"] == pytest.approx(5.0)
    assert (st["prewarms"], st["prewarm_failures"]) == (1, 1)
    s.schedule_tick(0, 250_000_000, sim_time=True)  # simulated time runs at another rate: not measured
    assert s.next_tick_ns is None and s.tick_late(10**9, sim_time=True) is None
    s.schedule_tick(0, None, sim_time=False)
    assert s.next_tick_ns is None
    s.schedule_tick(0, 1, sim_time=False)
    s.forget_tick()
    assert s.tick_late(10**9, sim_time=False) is None


def test_tick_lateness_still_recorded_once_the_window_is_full():
    s = DecisionStats(window=2)
    for _ in range(3):
        before = s.decisions
        s.decided(0.001, beep=False)
        s.tick_done(0.001, before)
    assert len(s.tick_lateness) == 2 and s.stats()["tick_to_publish_p50_ms"] == pytest.approx(2.0)
