"""PointCloud2 / Odometry conversions: round trip and every malformed-message case."""
from __future__ import annotations

import math

import numpy as np
import pytest

conv = pytest.importorskip("l2b_nav.ros.conversions")
from sensor_msgs.msg import PointField  # noqa: E402
from std_msgs.msg import Header  # noqa: E402


def humans(n=4, seed=0):
    rng = np.random.default_rng(seed)
    h = rng.normal(size=(n, 5))
    h[:, 4] = 0.3
    return h


def cloud(n=4):
    return conv.humans_to_cloud(humans(n), Header(frame_id="map"))


def test_round_trip_layout_and_values():
    h = humans(5)
    msg = conv.humans_to_cloud(h, Header(frame_id="map"))
    assert [(f.name, f.datatype, f.offset) for f in msg.fields] == [
        ("x", PointField.FLOAT32, 0), ("y", PointField.FLOAT32, 4), ("z", PointField.FLOAT32, 8),
        ("vx", PointField.FLOAT32, 12), ("vy", PointField.FLOAT32, 16), ("radius", PointField.FLOAT32, 20),
        ("id", PointField.UINT32, 24)]
    assert msg.point_step == 28 and msg.width == 5 and msg.height == 1 and msg.row_step == 140
    assert len(msg.data) == 140
    np.testing.assert_allclose(conv.cloud_to_humans(msg), h.astype(np.float32), rtol=0, atol=0)
    ids = np.frombuffer(bytes(msg.data), dtype=np.uint32).reshape(5, 7)[:, 6]
    assert ids.tolist() == [0, 1, 2, 3, 4]


def test_empty_cloud():
    msg = conv.humans_to_cloud(np.zeros((0, 5)), Header())
    assert conv.cloud_to_humans(msg).shape == (0, 5)


def test_reordered_fields_and_padding_are_read():
    h = humans(3)
    rec = np.zeros(3, dtype=np.dtype({"names": ["radius", "vy", "vx", "y", "x"], "formats": ["<f4"] * 5,
                                      "offsets": [0, 4, 8, 12, 16], "itemsize": 32}))
    for i, name in enumerate(["x", "y", "vx", "vy", "radius"]):
        rec[name] = h[:, i]
    msg = cloud(0)
    msg.fields = [PointField(name=n, offset=o, datatype=PointField.FLOAT32, count=1)
                  for n, o in zip(["radius", "vy", "vx", "y", "x"], [0, 4, 8, 12, 16])]
    msg.point_step, msg.width, msg.row_step, msg.data = 32, 3, 96, rec.tobytes()
    np.testing.assert_allclose(conv.cloud_to_humans(msg), h.astype(np.float32))


@pytest.mark.parametrize("breaker, match", [
    (lambda m: setattr(m, "fields", [f for f in m.fields if f.name != "vx"]), "missing field"),
    (lambda m: setattr(m.fields[5], "datatype", PointField.FLOAT64), "radius.*FLOAT64"),
    (lambda m: setattr(m.fields[0], "datatype", PointField.UINT8), "'x' is UINT8"),
    (lambda m: setattr(m.fields[6], "datatype", PointField.FLOAT32), "'id' is FLOAT32"),
    (lambda m: setattr(m, "point_step", 27), "row_step|fit"),
    (lambda m: (setattr(m, "point_step", 13), setattr(m, "row_step", 13 * m.width)), "does not fit|data bytes"),
    (lambda m: setattr(m, "point_step", 0), "point_step"),
    (lambda m: setattr(m, "data", bytes(m.data)[:-1]), "data bytes"),
    (lambda m: setattr(m, "width", m.width + 1), "row_step|data bytes"),
    (lambda m: setattr(m.fields[1], "offset", 2), "overlap"),
])
def test_malformed_clouds_are_rejected(breaker, match):
    msg = cloud()
    breaker(msg)
    with pytest.raises(conv.ObservationError, match=match):
        conv.cloud_to_humans(msg)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_values_are_rejected(bad):
    h = humans(3)
    h[1, 2] = bad
    with pytest.raises(conv.ObservationError, match="NaN or infinite"):
        conv.cloud_to_humans(conv.humans_to_cloud(h, Header()))


def test_non_positive_radius_rejected():
    h = humans(2)
    h[0, 4] = 0.0
    with pytest.raises(conv.ObservationError, match="radius"):
        conv.cloud_to_humans(conv.humans_to_cloud(h, Header()))


def test_odom_round_trip_and_nan():
    msg = conv.robot_to_odom([1.0, -2.0], [0.5, 0.25], Header(frame_id="map"))
    pos, vel = conv.odom_to_robot(msg)
    assert pos.tolist() == [1.0, -2.0] and vel.tolist() == [0.5, 0.25]
    msg.pose.pose.position.x = math.nan
    with pytest.raises(conv.ObservationError):
        conv.odom_to_robot(msg)


def test_odom_body_twist_rotated_to_map():
    msg = conv.robot_to_odom([0.0, 0.0], [1.0, 0.0], Header())
    msg.pose.pose.orientation.z, msg.pose.pose.orientation.w = math.sin(math.pi / 4), math.cos(math.pi / 4)
    _, vel = conv.odom_to_robot(msg)  # yaw 90 degrees: body +x is map +y
    np.testing.assert_allclose(vel, [0.0, 1.0], atol=1e-12)


def test_stamps():
    ns = 12 * 10**9 + 250_000_000
    assert conv.to_ns(conv.to_time(ns)) == ns
