"""Placing body- and sensor-frame detections with the odometry history, the humans_timeout rule, PoseArray decoding."""
from __future__ import annotations

import math

import numpy as np
import pytest
from geometry_msgs.msg import PoseArray
from std_msgs.msg import Header

from l2b_nav.ros import conversions as conv
from l2b_nav.ros import observations as obs
from l2b_nav.ros.placement import BODY, SENSOR, WORLD, OdomHistory, PlacementError, frame_kind, place

S = 1_000_000_000


def test_frame_kind_sorts_world_body_sensor_and_unusable_frames():
    body = ("base_link", "base_footprint")
    assert frame_kind("odom", "odom", body, "laser") == WORLD
    assert frame_kind("base_footprint", "odom", body, "laser") == BODY
    assert frame_kind("laser", "odom", body, "laser") == SENSOR
    assert frame_kind("laser", "odom", body, "") is None  # no sensor_frame set: a frame the node cannot place
    assert frame_kind("map", "odom", body, "laser") is None
    assert frame_kind("map", None, body, "laser") == WORLD  # before odometry: taken as odometry's frame


def test_place_applies_the_sensor_offset_then_the_robot_pose():
    # a sensor 0.2 m ahead of the body, turned left by 90 deg; the robot at (1, 2) facing +y
    offset = (0.2, 0.0, math.pi / 2)
    p = place([[1.0, 0.0]], np.array([1.0, 2.0]), math.pi / 2, offset)
    # in the body frame: (0.2, 0) + R(90)(1, 0) = (0.2, 1); in the world: (1, 2) + R(90)(0.2, 1) = (0, 2.2)
    np.testing.assert_allclose(p, [[0.0, 2.2]], atol=1e-12)
    np.testing.assert_allclose(place(np.zeros((0, 2)), np.zeros(2), 1.0), np.zeros((0, 2)))
    np.testing.assert_allclose(place([[3.0, -1.0]], np.array([0.5, 0.5]), 0.0), [[3.5, -0.5]])


def test_odom_history_interpolates_extrapolates_and_refuses():
    h = OdomHistory(span_s=1.0)
    with pytest.raises(PlacementError, match="no odometry yet"):
        h.pose_at(0, 1.0)
    h.add(10 * S, [0.0, 0.0], math.pi - 0.1, [1.0, 0.0], 0.4)
    h.add(10 * S + S // 2, [0.5, 0.0], -math.pi + 0.1, [1.0, 0.0], 0.4)  # yaw crosses +-pi
    pos, yaw = h.pose_at(10 * S + S // 4, 1.0)
    np.testing.assert_allclose(pos, [0.25, 0.0])
    assert abs(math.remainder(yaw - math.pi, math.tau)) < 1e-9  # the short way round, not through 0
    pos, yaw = h.pose_at(10 * S + S // 2, 1.0)  # an exact stamp
    np.testing.assert_allclose(pos, [0.5, 0.0])
    pos, yaw = h.pose_at(11 * S, 1.0)  # 0.5 s after the newest: moved on at its velocity and turn rate
    np.testing.assert_allclose(pos, [1.0, 0.0])
    assert yaw == pytest.approx(math.remainder(-math.pi + 0.1 + 0.2, math.tau))
    with pytest.raises(PlacementError, match="after the newest odometry"):
        h.pose_at(12 * S, 1.0)
    with pytest.raises(PlacementError, match="before the oldest odometry"):
        h.pose_at(9 * S, 1.0)
    for k in range(1, 5):  # the span: older entries go
        h.add(11 * S + k * S // 2, [0.0, 0.0], 0.0, [0.0, 0.0])
    assert h.stamps[0] >= h.stamps[-1] - S
    h.add(S, [9.0, 9.0], 0.0, [0.0, 0.0])  # stamps back: a restarted source, the history starts over
    assert h.stamps == [S]


def _cloud(age_s, arrived_s_ago, now_ros, now_steady):
    return obs.Humans(now_ros - int(age_s * 1e9), now_steady - arrived_s_ago, np.zeros((0, 5)), None, "odom")


@pytest.mark.parametrize("age, humans_timeout, expect", [
    (0.5, 5.0, (None, False)),  # fresh: used
    (2.0, 5.0, (None, True)),  # older than observation_timeout, detector alive: nobody in view
    (6.0, 5.0, ("humans_timeout=5.0", False)),  # silence too long: the detector is dead
    (0.8, 0.5, ("humans_timeout=0.5", False)),  # humans_timeout below observation_timeout: it rules
    (1.5, 1.0, ("humans_timeout=1.0", False)),  # the default: stale = dead, as before the rule
])
def test_humans_rule_tells_no_one_seen_from_a_dead_detector(age, humans_timeout, expect):
    now_ros, now_steady = 100 * S, 50.0
    why, nobody = obs.humans_rule(_cloud(age, age, now_ros, now_steady), now_ros, now_steady, 1.0, humans_timeout,
                                  False)
    assert nobody is expect[1]
    assert (why is None) if expect[0] is None else (expect[0] in why and "robot stopped" in why)


def test_humans_rule_counts_wall_time_since_arrival_too():
    now_ros, now_steady = 100 * S, 50.0
    why, _ = obs.humans_rule(_cloud(0.0, 6.0, now_ros, now_steady), now_ros, now_steady, 1.0, 5.0, True)
    assert "arrived 6 s ago" in why  # a frozen clock does not keep a dead detector alive


def test_pose_array_decoding():
    hdr = Header(frame_id="laser")
    msg = conv.detections_to_poses([[1.0, 2.0], [-3.0, 0.5]], hdr)
    det = conv.poses_to_detections(msg)
    np.testing.assert_allclose(det.xy, [[1.0, 2.0], [-3.0, 0.5]])
    assert det.vel is None and det.ids is None and det.radius is None
    empty = conv.poses_to_detections(PoseArray(header=hdr))
    assert empty.xy.shape == (0, 2)
    msg.poses[1].position.y = math.nan
    with pytest.raises(conv.ObservationError, match=r"^/humans: 1 of 2 pose\(s\) with NaN or infinite positions$"):
        conv.poses_to_detections(msg)
