"""The policy node's robot (l2b_nav.ros.motion, no ROS): profile checks, acceleration limits, the goal test."""
from __future__ import annotations

import math

import numpy as np
import pytest

from l2b_nav.learn.robot_loop import limit_holonomic, limit_unicycle
from l2b_nav.ros.motion import PROFILE_PARAMS, RobotProfile, goal_reached
from l2b_nav.sim.config import EnvConfig


def test_no_limits_return_the_command_bit_for_bit():
    rng = np.random.default_rng(0)
    for _ in range(200):
        prev, cmd = tuple(rng.normal(size=2)), tuple(rng.normal(size=2))
        assert limit_holonomic(prev, cmd, 0.25, 0.0) is cmd
        assert limit_unicycle(prev, cmd, 0.25, 0.0, 0.0, 0.0) == cmd


def test_holonomic_change_bounded_in_norm_and_direction_kept():
    out = limit_holonomic((0.0, 0.0), (0.0, 1.0), 0.25, 1.0)
    assert out == pytest.approx((0.0, 0.25))
    out = limit_holonomic((1.0, 0.0), (0.0, 1.0), 0.25, 2.0)  # a turn: the change (-1, 1) shortened to 0.5
    assert math.hypot(out[0] - 1.0, out[1]) == pytest.approx(0.5)
    assert out == pytest.approx((1.0 - 0.5 / math.sqrt(2), 0.5 / math.sqrt(2)))
    assert limit_holonomic((0.9, 0.0), (1.0, 0.0), 0.25, 1.0) == (1.0, 0.0)  # within reach: exact
    v = (0.0, 0.0)
    for _ in range(4):  # 1 m/s^2 at 4 Hz: full speed after 4 periods
        v = limit_holonomic(v, (0.0, 1.0), 0.25, 1.0)
    assert v == pytest.approx((0.0, 1.0))


def test_unicycle_turn_rate_clipped_and_changes_bounded():
    assert limit_unicycle((0.0, 0.0), (1.0, 3.0), 0.25, 0.0, 0.0, 2.0) == (1.0, 2.0)
    assert limit_unicycle((0.0, 0.0), (1.0, -3.0), 0.25, 0.0, 0.0, 2.0) == (1.0, -2.0)
    v, w = limit_unicycle((0.5, 1.0), (1.0, -3.0), 0.25, 1.0, 4.0, 2.0)
    assert (v, w) == pytest.approx((0.75, 0.0))  # speed +0.25, turn rate -1 (from 1 toward the clipped -2)
    assert limit_unicycle((0.5, 0.0), (0.0, 0.0), 0.25, 1.0, 4.0, 2.0) == pytest.approx((0.25, 0.0))  # braking too


def test_goal_reached_is_the_papers_success_test():
    assert goal_reached((0.0, 3.71), (0.0, 4.0), 0.3)
    assert not goal_reached((0.0, 0.3), (0.0, 0.0), 0.3)  # exactly r away: not yet (World: distance < r)
    assert goal_reached(np.array([1.0, 1.0]), np.array([1.2, 1.2]), 0.3)


@pytest.mark.parametrize("change, match", [
    ({"kinematics": "diff"}, "kinematics='diff' is unknown: use one of holonomic, unicycle"),
    ({"accel_max": -1.0}, "accel_max=-1.0 is invalid: a limit is >= 0"),
    ({"omega_max": math.nan}, "omega_max=nan is invalid"),
    ({"angular_accel_max": -0.1}, "angular_accel_max=-0.1 is invalid"),
    ({"v_pref": 0.0}, "v_pref=0.0 is invalid: expected a positive number"),
])
def test_bad_profile_one_line(change, match):
    with pytest.raises(ValueError, match=match) as info:
        RobotProfile(**change).check()
    assert "\n" not in str(info.value) and "does not move" in str(info.value)


def test_paper_robot_defaults():
    paper = RobotProfile()
    paper.check()
    assert PROFILE_PARAMS == ("kinematics", "robot_radius", "v_pref", "omega_max", "accel_max", "angular_accel_max")
    cfg = EnvConfig()
    assert (paper.robot_radius, paper.v_pref, paper.accel_max) == (cfg.robot_radius, cfg.v_pref, cfg.accel_max)


def test_a_limit_the_planner_met_passes_unchanged_despite_rounding():
    """A planner that limited its own command (a model trained with the limit) rounds differently: it passes."""
    cmd = 0.3 + 0.25 * (1.0 + 1e-12)  # 1 ulp-scale over 0.3 + 1 m/s^2 * 0.25 s
    assert limit_unicycle((0.3, 0.0), (cmd, 0.0), 0.25, 1.0, 0.0, 0.0)[0] == cmd
    assert limit_holonomic((0.3, 0.0), (cmd, 0.0), 0.25, 1.0) == (cmd, 0.0)
    assert limit_unicycle((0.3, 0.0), (0.3 + 0.26, 0.0), 0.25, 1.0, 0.0, 0.0)[0] == pytest.approx(0.55)  # a real excess
