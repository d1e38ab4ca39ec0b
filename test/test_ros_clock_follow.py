"""l2b_nav.ros.clock_follow: the policy node's clock, trigger and stamp order, without ROS."""
from __future__ import annotations

import pytest

from l2b_nav.ros.clock_follow import CLOCK_GONE_CHECKS, ClockFollower, resolve_trigger, stamp_order


@pytest.mark.parametrize("trigger, sim_time, expected", [
    ("auto", True, "stamp"), ("auto", False, "rate"),
    ("stamp", False, "stamp"), ("stamp", True, "stamp"), ("rate", True, "rate"), ("rate", False, "rate")])
def test_auto_trigger_is_stamp_on_simulated_time_else_rate(trigger, sim_time, expected):
    assert resolve_trigger(trigger, sim_time) == expected


def test_follower_switches_to_sim_time_when_a_clock_appears_and_back_after_it_is_gone():
    f = ClockFollower(explicit=False)
    assert f.check(has_clock=False, sim_time=False) is None  # wall time, no clock: stay
    assert f.check(has_clock=True, sim_time=False) is True  # a /clock publisher appeared
    assert f.check(has_clock=True, sim_time=True) is None  # on it: stay
    for _ in range(CLOCK_GONE_CHECKS - 1):
        assert f.check(has_clock=False, sim_time=True) is None  # gone for one check: not yet
    assert f.check(has_clock=False, sim_time=True) is False  # gone for CLOCK_GONE_CHECKS in a row: wall time
    assert f.gone == 0


def test_a_clock_seen_again_resets_the_count_and_an_arrival_check_never_leaves_sim_time():
    f = ClockFollower(explicit=False)
    assert f.check(False, True) is None and f.gone == 1
    assert f.check(True, True) is None and f.gone == 0  # back: counting starts over
    for _ in range(5):
        assert f.check(False, True, now_check=True) is None  # an input's arrival never counts a clock gone
    assert f.gone == 0
    assert f.check(True, False, now_check=True) is True  # but it may follow a new clock at once


def test_explicit_use_sim_time_is_never_changed():
    f = ClockFollower(explicit=True)
    assert f.check(True, False) is None and f.check(False, True) is None
    assert not f.wants_check(False) and not f.wants_check(True)
    assert ClockFollower(False).wants_check(False) and not ClockFollower(False).wants_check(True)


def test_log_lines():
    f = ClockFollower(explicit=False)
    assert f.message(True, "stamp").startswith("a /clock publisher appeared: following /clock (use_sim_time true, "
                                               "trigger stamp)")
    assert f.message(False, "rate") == "no /clock publisher any more: back on wall time (use_sim_time false, " \
                                       "trigger rate)"
    assert f.describe(False) == "wall time, following /clock when a publisher of it appears"
    assert ClockFollower(True).describe(True) == "simulated time (use_sim_time:=true given)"
    assert ClockFollower(True).describe(False) == "wall time (use_sim_time:=false given)"


S = 10**9


@pytest.mark.parametrize("stamp, trigger, answered, latest, expected", [
    (5 * S, "stamp", 4 * S, None, "new"),  # stamp trigger: newer than the latest answered
    (4 * S, "stamp", 4 * S, 9 * S, "old"),  # already answered (the topic's latest does not matter)
    (3 * S, "stamp", 4 * S, None, "old"),  # behind, within observation_timeout: a late duplicate
    (2 * S, "stamp", 4 * S, None, "restart"),  # more than observation_timeout behind: the source restarted
    (0, "stamp", -1, None, "new"),  # nothing answered yet
    (1 * S, "rate", 9 * S, None, "new"),  # rate trigger: the first input of its topic
    (5 * S, "rate", 9 * S, 4 * S, "new"),  # newer than the topic's latest (what was answered does not matter)
    (4 * S, "rate", -1, 4 * S, "old"),
    (2 * S, "rate", -1, 4 * S, "restart"),
])
def test_stamp_order(stamp, trigger, answered, latest, expected):
    assert stamp_order(stamp, trigger, answered, latest, limit_s=1.5) == expected


def test_stamp_order_limit_is_inclusive():
    assert stamp_order(0, "stamp", S, None, limit_s=1.0) == "old"  # exactly observation_timeout behind
    assert stamp_order(0, "stamp", S + 1, None, limit_s=1.0) == "restart"
