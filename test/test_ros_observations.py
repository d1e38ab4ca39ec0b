"""l2b_nav.ros.observations: the policy node's inputs and their checks, without ROS."""
from __future__ import annotations

import numpy as np
import pytest

from l2b_nav.learn.robot_loop import predict as predict_states
from l2b_nav.ros.observations import Goal, Humans, Odom, frames_differ, robot_state, silence, stale
from l2b_nav.sense.tracking import prediction_margin

S = 10**9


def humans(stamp=0, frame="map"):
    return Humans(stamp, 0.0, np.array([[1.0, 2.0, 1.0, -0.5, 0.3]]), np.array([7]), frame)


def odom(frame="map"):
    return Odom(0, 0.0, np.array([0.5, -4.0]), np.array([0.1, 0.9]), 0.3, frame)


def goal(start=0, frame="map"):
    return Goal(0, start, np.array([0.0, 4.0]), frame)


def test_frames_must_agree_with_odom():
    assert frames_differ(humans(), odom(), goal()) is None
    why = frames_differ(humans(frame="laser"), odom(), goal())
    assert why.startswith("frames differ: /humans is in 'laser' but /odom in 'map'") and "no TF" in why
    assert "/goal is in 'odom'" in frames_differ(humans(), odom(), goal(frame="odom"))


def test_stale_by_stamp_by_arrival_and_from_the_future():
    assert stale([("x", 10 * S, 100.0)], 10 * S + S // 2, 100.5, limit=1.0, sim_time=True) is None
    why = stale([("/odom", 10 * S, 100.0)], 12 * S, 100.1, limit=1.0, sim_time=False)
    assert why.startswith("stale observation: /odom is 2 s old by its stamp (> observation_timeout=1.0 s)")
    assert "use_sim_time:=true" in why  # the hint on wall time
    assert "use_sim_time" not in stale([("/odom", 10 * S, 100.0)], 12 * S, 100.1, 1.0, sim_time=True)
    why = stale([("/humans", 10 * S, 100.0)], 10 * S, 101.5, limit=1.0, sim_time=True)
    assert why.startswith("stale observation: /humans arrived 1.5 s ago (wall time")
    ahead = [("/humans", 12 * S, 100.0)]
    assert stale(ahead, 10 * S, 100.0, 1.0, True) is None  # the stamp trigger does not check the future
    assert "stamped 2 s in the future (clocks disagree)" in stale(ahead, 10 * S, 100.0, 1.0, True, future=True)
    assert stale([("a", 10 * S, 100.0), ("b", 5 * S, 100.0)], 10 * S, 100.0, 1.0, True).startswith(
        "stale observation: b")  # each input has its own age


def predict(h, g, now_ns):
    """The node's pedestrian prediction (``learn.robot_loop.predict``) of a cloud and a goal."""
    return predict_states(h.states, h.stamp, now_ns, g.start)


def test_predict_moves_pedestrians_to_the_decision_time_and_times_the_episode_from_the_goal():
    h = humans(stamp=10 * S)
    moved, t = predict(h, goal(start=8 * S), 10 * S + S // 2)
    np.testing.assert_allclose(moved[0], [1.5, 1.75, 1.0, -0.5, 0.3 + prediction_margin(0.5)])  # widened
    assert t == pytest.approx(2.5)
    assert h.states[0, 0] == 1.0  # the kept cloud is untouched
    same, t = predict(h, goal(start=20 * S), 9 * S)  # never backwards, never a negative time
    np.testing.assert_allclose(same, h.states)
    assert t == 0.0


def test_robot_state_is_the_planners_layout():
    assert robot_state(odom(), goal(), 0.3, 1.0, 1.2).tolist() == [0.5, -4.0, 0.1, 0.9, 0.3, 0.0, 4.0, 1.0, 0.0, 1.2]


def test_goal_same():
    g = goal()
    assert g.same(0, "map", np.array([0.0, 4.0])) and not g.same(1, "map", np.array([0.0, 4.0]))
    assert not g.same(0, "odom", np.array([0.0, 4.0])) and not g.same(0, "map", np.array([0.0, 4.1]))


def test_silence_by_ros_time_or_wall_time():
    assert silence(None, 100 * S, 100.0, 1.0) is None  # standing: nothing to stop
    assert silence((10 * S, 50.0), 10 * S + S // 2, 50.5, 1.0) is None
    assert silence((10 * S, 50.0), 10 * S, 51.5, 1.0) == \
        "no observation for 1.50 s wall time (> observation_timeout=1.0 s): robot stopped"
    assert "2.00 s ROS time" in silence((10 * S, 50.0), 12 * S, 50.1, 1.0)
