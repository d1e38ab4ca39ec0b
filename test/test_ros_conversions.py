"""PointCloud2 / Odometry conversions: round trip and every malformed-message case."""
from __future__ import annotations

import math

import numpy as np
import pytest
from sensor_msgs.msg import PointField
from std_msgs.msg import Header

from l2b_nav.ros import conversions as conv
from l2b_nav.sense.tracking import VelocityEstimator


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
    (lambda m: setattr(m, "fields", [f for f in m.fields if f.name != "x"]), r"missing field\(s\) \['x'\]"),
    (lambda m: setattr(m, "fields", [f for f in m.fields if f.name != "vx"]), "'vy' without 'vx'"),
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
    pos, vel, yaw = conv.odom_to_robot(msg)
    assert pos.tolist() == [1.0, -2.0] and vel.tolist() == [0.5, 0.25] and yaw == 0.0
    msg.pose.pose.position.x = math.nan
    with pytest.raises(conv.ObservationError, match="NaN"):
        conv.odom_to_robot(msg)


def test_odom_body_twist_rotated_to_map():
    msg = conv.robot_to_odom([0.0, 0.0], [1.0, 0.0], Header())
    msg.pose.pose.orientation.z, msg.pose.pose.orientation.w = math.sin(math.pi / 4), math.cos(math.pi / 4)
    _, vel, yaw = conv.odom_to_robot(msg)  # yaw 90 degrees: body +x is map +y
    np.testing.assert_allclose(vel, [0.0, 1.0], atol=1e-12)
    assert yaw == pytest.approx(math.pi / 2)


@pytest.mark.parametrize("yaw", [0.3, math.pi / 2, -2.5, math.pi])
def test_odom_rep105_twist_in_body_frame_round_trip(yaw):
    msg = conv.robot_to_odom([1.0, 2.0], [0.6, -0.8], Header(frame_id="odom"), yaw=yaw)
    twist = msg.twist.twist.linear  # the body-frame twist: the world velocity rotated by -yaw
    np.testing.assert_allclose([twist.x, twist.y], conv.rotate(0.6, -0.8, -yaw), atol=1e-12)
    assert math.hypot(twist.x, twist.y) == pytest.approx(1.0)
    pos, vel, got_yaw = conv.odom_to_robot(msg)
    np.testing.assert_allclose(vel, [0.6, -0.8], atol=1e-12)
    assert math.remainder(got_yaw - yaw, math.tau) == pytest.approx(0.0, abs=1e-12)


def test_unset_orientation_reads_as_identity():
    msg = conv.robot_to_odom([0.0, 0.0], [1.0, 0.0], Header())
    msg.pose.pose.orientation.w = 0.0  # an Odometry() nobody filled in: all zeros
    assert conv.odom_to_robot(msg)[2] == 0.0


# -- detector clouds (x, y; optional vx, vy, radius, id) -------------------------------------------
def test_detector_cloud_without_velocities_ids_radius():
    xy = np.array([[1.0, 2.0], [-0.5, 3.25]])
    det = conv.cloud_to_detections(conv.detections_to_cloud(xy, Header(frame_id="odom")))
    np.testing.assert_allclose(det.xy, xy)
    assert det.vel is None and det.radius is None and det.ids is None
    with pytest.raises(conv.ObservationError, match=r"missing field\(s\) \['vx', 'vy', 'radius'\]"):
        conv.cloud_to_humans(conv.detections_to_cloud(xy, Header()))


def test_detector_cloud_with_ids_and_radius():
    xy = np.array([[1.0, 2.0], [3.0, 4.0], [5.0, 6.0]])
    det = conv.cloud_to_detections(conv.detections_to_cloud(xy, Header(), radius=0.25, ids=[7, 3, 9]))
    assert det.ids.tolist() == [7, 3, 9] and det.radius.tolist() == [0.25] * 3 and det.vel is None
    h = conv.Detections(det.xy, np.ones((3, 2)), None, None).humans(default_radius=0.4)
    assert h[:, 4].tolist() == [0.4] * 3 and h[:, 2:4].tolist() == [[1.0, 1.0]] * 3


def test_duplicate_ids_rejected():
    msg = conv.detections_to_cloud(np.zeros((2, 2)), Header(), ids=[4, 4])
    with pytest.raises(conv.ObservationError, match="id 4 appears more than once"):
        conv.cloud_to_detections(msg)


def test_crowd_sim_cloud_reads_as_detections_with_everything():
    h = humans(3)
    det = conv.cloud_to_detections(conv.humans_to_cloud(h, Header()))
    np.testing.assert_allclose(det.humans(), h.astype(np.float32))
    assert det.ids.tolist() == [0, 1, 2]


# -- velocity estimation -----------------------------------------------------------------------------
def test_velocities_by_id_from_consecutive_clouds():
    est = VelocityEstimator(max_speed=2.0, forget_s=1.0)
    _, v0, ids = est.update(10.0, [[0.0, 0.0], [5.0, 5.0]], [1, 2])
    assert v0.tolist() == [[0.0, 0.0], [0.0, 0.0]] and ids.tolist() == [1, 2]  # first sight: standing
    _, v1, _ = est.update(10.1, [[5.0, 4.9], [0.1, 0.0]], [2, 1])  # rows reordered: matched by id
    np.testing.assert_allclose(v1, [[0.0, -1.0], [1.0, 0.0]], atol=1e-9)
    _, v2, _ = est.update(10.2, [[0.2, 0.0], [3.0, 3.0]], [1, 8])  # 8 is new
    np.testing.assert_allclose(v2, [[1.0, 0.0], [0.0, 0.0]], atol=1e-9)
    _, v3, _ = est.update(11.5, [[0.3, 0.0]], [1])  # unseen for longer than forget_s: a new track
    assert v3.tolist() == [[0.0, 0.0]]
    _, v4, _ = est.update(11.6, [[2.3, 0.0]], [1])  # 20 m/s: not plausible, a new pedestrian
    assert v4.tolist() == [[0.0, 0.0]]


def test_velocities_by_nearest_neighbour_without_ids():
    est = VelocityEstimator(max_speed=2.0, forget_s=1.0)
    _, _, ids0 = est.update(0.0, [[0.0, 0.0], [3.0, 0.0]])
    _, v1, ids1 = est.update(0.1, [[3.0, 0.1], [0.1, 0.0], [8.0, 8.0]])
    np.testing.assert_allclose(v1, [[0.0, 1.0], [1.0, 0.0], [0.0, 0.0]], atol=1e-9)
    assert ids1[0] == ids0[1] and ids1[1] == ids0[0]  # tracks keep their ids
    assert ids1[2] not in ids0 and len(set(ids1.tolist())) == 3
    _, v2, ids2 = est.update(0.2, [[0.2, 0.0]])
    np.testing.assert_allclose(v2, [[1.0, 0.0]], atol=1e-9)
    assert ids2[0] == ids0[0]


def test_nearest_neighbour_tracks_keep_their_ids_through_a_missed_cloud():
    """Without ids a pedestrian missed for a cloud is coasted under its id and matched again at its prediction; no
    second track appears for it."""
    est = VelocityEstimator(max_speed=2.0, forget_s=1.0)
    _, _, ids0 = est.update(0.0, [[0.0, 0.0], [3.0, 0.0]])
    est.update(0.1, [[0.1, 0.0], [3.0, 0.0]])  # the first walks +x at 1 m/s
    _, _, ids2 = est.update(0.2, [[3.0, 0.0]])  # the walker missed
    xy, vel, cids = est.coasted(0.2, ids2)
    assert cids.tolist() == [ids0[0]] and np.allclose(xy, [[0.2, 0.0]]) and np.allclose(vel, [[1.0, 0.0]])
    _, v3, ids3 = est.update(0.3, [[0.3, 0.0], [3.0, 0.0]])  # back where its prediction says
    assert ids3.tolist() == ids0.tolist() and np.allclose(v3, [[1.0, 0.0], [0.0, 0.0]])
    assert len(est.coasted(0.3, ids3)[2]) == 0 and len(est.tracks) == 2


def test_a_new_detector_noise_keeps_the_tracks():
    est = VelocityEstimator(max_speed=2.0, forget_s=1.0)
    est.update(0.0, [[0.0, 0.0]], [4])
    est.update(0.25, [[0.25, 0.0]], [4])
    est.set_noise(0.05)
    assert est.margin == pytest.approx(0.15) and est.tracks[4].cov is not None
    _, v, ids = est.update(0.5, [[0.5, 0.0]], [4])
    assert ids.tolist() == [4] and 0.5 < v[0, 0] < 1.5  # the filter starts from the track's velocity
    with pytest.raises(ValueError, match="position_noise"):
        est.set_noise(float("nan"))


def test_stamps():
    ns = 12 * 10**9 + 250_000_000
    assert conv.to_ns(conv.to_time(ns)) == ns
