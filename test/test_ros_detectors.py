"""The policy node fed by an off-the-shelf people detector: PoseArray in the sensor's frame, placed with the odometry
at its stamp; "no one seen" vs "the detector is dead" (humans_timeout); bad detector messages."""
from __future__ import annotations

import math
import time

import numpy as np
import pytest
from geometry_msgs.msg import PoseArray
from rclpy.parameter import Parameter
from std_msgs.msg import Header

from l2b_nav.ros import conversions as conv
from l2b_nav.ros.crowd_sim_node import OBS_QOS
from l2b_nav.ros.placement import place
from l2b_nav.ros.policy_node import PolicyNode
from l2b_nav.sense.tracking import prediction_margin

from .ros_util import ros_context, spinner, wait_for
from .test_ros_nodes import FakeSim, StubPlanner

SENSOR = (0.2, -0.1, math.pi / 2)  # the laser's pose in the body frame: ahead, right, turned left
PED = np.array([1.0, 0.5])  # a pedestrian standing still (world)


def robot_at(t: float) -> tuple[np.ndarray, float, np.ndarray, float]:
    """The robot's pose, world velocity and turn rate at ``t`` s: driving +y at 0.8 m/s while turning at 0.5 rad/s."""
    return np.array([0.0, -4.0 + 0.8 * t]), 0.3 + 0.5 * t, np.array([0.0, 0.8]), 0.5


def in_sensor(xy_world: np.ndarray, t: float) -> np.ndarray:
    """World points seen from the laser at ``t`` (the inverse of placement.place)."""
    pos, yaw, _, _ = robot_at(t)
    c, s = math.cos(yaw), math.sin(yaw)
    body = (np.atleast_2d(xy_world) - pos) @ np.array([[c, -s], [s, c]])
    body -= SENSOR[:2]
    c, s = math.cos(SENSOR[2]), math.sin(SENSOR[2])
    return body @ np.array([[c, -s], [s, c]])


def detector_setup(ctx, ex, planner, **params):
    """A policy node on wall time with the rate trigger, PoseArray detections remapped to ``people``."""
    params = {"use_sim_time": False, "trigger": "rate", "control_rate": 20.0, "humans_type": "PoseArray",
              "cmd_vel_frame": "world", **params}
    node = PolicyNode(planner=planner, context=ctx, cli_args=["--ros-args", "-r", "humans:=people"],
                      parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])
    ex.add_node(node)
    planner.calls.clear()
    sim = FakeSim(ctx, ex, node.cmd_type)  # odometry, goal, and the replies
    people = sim.node.create_publisher(PoseArray, "people", OBS_QOS)
    spin = spinner(ex)
    wait_for(lambda: people.get_subscription_count() and sim.odom.get_subscription_count()
             and sim.goal.get_subscription_count(), 10, spin, "policy subscriptions")
    return node, sim, people, spin


def test_pose_array_in_the_laser_frame_is_placed_with_the_odometry_at_its_stamp(capfd):
    with ros_context() as (ctx, ex):
        planner = StubPlanner(vx=0.0, vy=1.0)
        node, sim, people, spin = detector_setup(ctx, ex, planner, sensor_frame="laser", sensor_x=SENSOR[0],
                                                 sensor_y=SENSOR[1], sensor_yaw=SENSOR[2])
        sim.send_goal(time.time_ns(), frame="odom")
        t0 = time.time_ns()
        next_scan = t0 + 200_000_000  # the detector starts after the odometry
        while len(planner.calls) < 10 and time.time_ns() - t0 < 10 * 10**9:
            now = time.time_ns()
            t = (now - t0) * 1e-9
            pos, yaw, vel, omega = robot_at(t)
            sim.send_odom(now, frame="odom", yaw=yaw, pos=pos, vel=vel)
            if now >= next_scan:  # a 10 Hz detector whose scans are stamped 60 ms before they are published
                ts = now - 60_000_000
                people.publish(conv.detections_to_poses(in_sensor(PED, (ts - t0) * 1e-9),
                                                        Header(stamp=conv.to_time(ts), frame_id="laser")))
                next_scan = now + 100_000_000
            spin(0.015)
        assert len(planner.calls) >= 10
        for call in planner.calls[3:]:  # after the first scans: a velocity estimate from two placed positions
            assert call.humans.shape == (1, 5)
            np.testing.assert_allclose(call.humans[0, :2], PED, atol=0.02)  # where it stands, not where the robot was
            assert np.hypot(*call.humans[0, 2:4]) < 0.1  # standing still in the world (the robot's motion removed)
        # the latest odometry instead of the scan's would put it off by the robot's motion over 60 ms
        pos, yaw, _, _ = robot_at(0.06)
        late = place(in_sensor(PED, 0.0), pos, yaw, SENSOR)[0]
        assert np.hypot(*(late - PED)) > 0.1
        assert sim.cmds[-1].linear.y == 1.0  # driving: nothing stopped the robot
    err = capfd.readouterr().err
    assert "Traceback" not in err and "ignored" not in err, err


@pytest.mark.parametrize("case", ["empty", "nan", "frame", "silent"])
def test_detector_faults_stop_the_robot_only_by_the_rule(case, capfd):
    """Empty PoseArrays keep the detector alive; NaN, a foreign frame or silence stop the robot after humans_timeout
    (here 1.2 s, observation_timeout 0.3 s) and not before; each is said once; good detections drive it again."""
    with ros_context() as (ctx, ex):
        planner = StubPlanner(vx=0.0, vy=1.0)
        node, sim, people, spin = detector_setup(ctx, ex, planner, observation_timeout=0.3, humans_timeout=1.2)
        sim.send_goal(time.time_ns(), frame="odom")

        def run(seconds, scan, until=None):
            """Odometry at ~60 Hz and ``scan(now)`` at ~10 Hz for ``seconds``; the replies sent meanwhile."""
            n, end, next_scan = len(sim.cmds), time.monotonic() + seconds, 0.0
            while time.monotonic() < end and not (until and until(sim.cmds[n:])):
                now = time.time_ns()
                sim.send_odom(now, frame="odom")
                if time.monotonic() >= next_scan:
                    scan(now)
                    next_scan = time.monotonic() + 0.1
                spin(0.015)
            return sim.cmds[n:]

        def good(now):
            people.publish(conv.detections_to_poses([[1.0, 0.0]], Header(stamp=conv.to_time(now), frame_id="odom")))

        def bad(now):
            hdr = Header(stamp=conv.to_time(now), frame_id="map" if case == "frame" else "odom")
            xy = {"empty": [], "nan": [[1.0, 0.0], [math.nan, 2.0]]}.get(case, [[1.0, 0.0]])
            if case != "silent":
                people.publish(conv.detections_to_poses(xy, hdr))

        moving = run(5.0, good, until=lambda c: sum(m.linear.y == 1.0 for m in c) >= 3)
        assert sum(m.linear.y == 1.0 for m in moving) >= 3
        t_last_good = time.monotonic()
        if case == "empty":
            cmds = run(2.0, bad)  # longer than humans_timeout: empty clouds are "no one seen", never a stop
            assert cmds and all(m.linear.y == 1.0 for m in cmds)
            assert planner.calls[-1].humans.shape == (0, 5)
        else:
            cmds = run(6.0, bad, until=lambda c: c and c[-1].linear.y == 0.0)
            assert cmds and cmds[-1].linear.y == 0.0, case  # stopped in the end ...
            assert time.monotonic() - t_last_good >= 1.2 * 0.9  # ... by the rule, not at the first bad message
            assert sum(m.linear.y == 1.0 for m in cmds) >= 3  # it drove on meanwhile
            if case == "silent":  # between observation_timeout and humans_timeout: nobody in view
                assert any(c.humans.shape == (0, 5) for c in planner.calls)
        again = run(5.0, good, until=lambda c: c and c[-1].linear.y == 1.0)
        assert again and again[-1].linear.y == 1.0  # the node kept running: good detections drive the robot again
    err = capfd.readouterr().err
    assert "Traceback" not in err
    reason = {"nan": "1 of 2 pose(s) with NaN or infinite positions: message ignored",
              "frame": "frames differ: /humans is in 'map' but /odom in 'odom'",
              "silent": "nobody in view", "empty": "nobody in view"}[case]
    assert sum(reason in line for line in err.splitlines()) == (0 if case == "empty" else 1), err
    if case != "empty":
        assert "humans_timeout=1.2 s): robot stopped" in err, err


@pytest.mark.parametrize("noise", [0.0, 0.05])
def test_detection_noise_filters_the_tracks_and_widens_the_pedestrians(noise, capfd):
    """detection_noise sigma: the planner sees each pedestrian 3 sigma wider (sense.tracking), plus the rate
    trigger's prediction margin, and the filtered velocity of a pedestrian standing in noisy detections stays small."""
    rng = np.random.default_rng(0)
    with ros_context() as (ctx, ex):
        planner = StubPlanner(vx=0.0, vy=0.0)
        node, sim, people, spin = detector_setup(ctx, ex, planner, detection_noise=noise)
        sim.send_goal(time.time_ns(), frame="odom")
        t0 = time.time_ns()
        next_scan = t0 + 100_000_000
        while len(planner.calls) < 30 and time.time_ns() - t0 < 10 * 10**9:
            now = time.time_ns()
            sim.send_odom(now, frame="odom", pos=np.array([0.0, -4.0]), vel=np.zeros(2))
            if now >= next_scan:
                xy = PED + noise * rng.standard_normal(2)
                people.publish(conv.detections_to_poses(xy[None], Header(stamp=conv.to_time(now), frame_id="odom")))
                next_scan = now + 100_000_000
            spin(0.015)
        assert len(planner.calls) >= 30
        radius = np.array([c.humans[0, 4] for c in planner.calls[10:]])
        assert np.all(radius >= 0.3 + 3 * noise) and np.all(radius < 0.3 + 3 * noise + prediction_margin(0.35))
        speed = np.array([np.hypot(*c.humans[0, 2:4]) for c in planner.calls[10:]])
        assert speed.max() < (0.01 if noise == 0.0 else 0.5)  # finite differences of sigma 0.05 at 10 Hz: ~0.7 m/s
    err = capfd.readouterr().err
    assert "Traceback" not in err, err


def test_actuation_delay_moves_the_ticks_inputs_to_when_the_command_acts(capfd):
    """actuation_delay: the rate trigger predicts a walker to tick + delay (RateLoop.delay_ns), at start and when
    set at run time."""
    with ros_context() as (ctx, ex):
        planner = StubPlanner(vx=0.0, vy=0.0)
        node, sim, people, spin = detector_setup(ctx, ex, planner, actuation_delay=0.5)
        assert node.loop.delay_ns == 500_000_000
        sim.send_goal(time.time_ns(), frame="odom")
        t0 = time.time_ns()
        next_scan = t0
        while len(planner.calls) < 8 and time.time_ns() - t0 < 10 * 10**9:
            now = time.time_ns()
            sim.send_odom(now, frame="odom", pos=np.array([0.0, -4.0]), vel=np.zeros(2))
            if now >= next_scan:  # walking +x at 1 m/s
                xy = np.array([[1.0 + (now - t0) * 1e-9, 0.5]])
                people.publish(conv.detections_to_poses(xy, Header(stamp=conv.to_time(now), frame_id="odom")))
                next_scan = now + 100_000_000
            spin(0.015)
        assert len(planner.calls) >= 8
        lead = [c.humans[0, 0] - (1.0 + c.t) for c in planner.calls[4:]]  # c.t: the episode time decided for
        assert np.allclose(lead, 0.0, atol=0.05)  # where the walker is when the command acts
        assert min(c.t for c in planner.calls[4:]) > 0.5  # the first tick already decides for 0.5 s ahead
        node.set_parameters([Parameter("actuation_delay", value=0.0)])
        assert node.loop.delay_ns == 0
    err = capfd.readouterr().err
    assert "Traceback" not in err, err
