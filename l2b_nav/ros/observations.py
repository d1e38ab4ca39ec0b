"""The policy node's inputs and the checks on them before a decision (no ROS in here).

:class:`Humans`, :class:`Odom` and :class:`Goal` are the latest /humans, /odom and /goal as the node keeps them
(stamps in ns of the ROS clock, arrivals in seconds of the steady clock). Before a decision the inputs must share
one frame (:func:`frames_differ`; the node has no TF) and be fresh (:func:`stale`); with the rate trigger the
pedestrians are predicted forward to the decision time (:func:`predict`). Each check returns the reason to stop
the robot, one log line, or None.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from l2b_nav.learn import robot_loop

GOAL_WAIT_S = 0.5  # wall seconds an observation may wait for the first goal before the robot is stopped


@dataclass
class Humans:
    stamp: int  # ns, header stamp
    arrival: float  # steady clock [s] when it arrived
    states: np.ndarray  # (N, 5) px, py, vx, vy, radius at ``stamp``
    ids: np.ndarray | None
    frame: str


@dataclass
class Odom:
    stamp: int
    arrival: float
    pos: np.ndarray
    vel: np.ndarray  # world frame
    yaw: float
    frame: str
    omega: float = 0.0  # turn rate [rad/s], the twist's angular.z


@dataclass
class Goal:
    stamp: int
    start: int  # ns: the episode's start for the planner's time (the stamp; arrival if the stamp is 0)
    xy: np.ndarray
    frame: str
    topic: str = "goal"  # goal (latched) or goal_pose (volatile, RViz)
    state: str = "active"  # goal_status: active, reached or aborted
    left: bool = False  # the robot has been out of the tolerance again after it reached the goal (logged once)

    def same(self, stamp: int, frame: str, xy: np.ndarray) -> bool:
        """The same goal again (a latched re-delivery)."""
        return self.stamp == stamp and self.frame == frame and np.array_equal(self.xy, xy)


def frames_differ(h: Humans, o: Odom, g: Goal) -> str | None:
    for what, frame in (("/humans", h.frame), ("/goal", g.frame)):
        if frame != o.frame:
            return (f"frames differ: {what} is in {frame!r} but /odom in {o.frame!r} (the policy has no TF; "
                    "publish /goal in odometry's frame and /humans in it, in base_frame or in sensor_frame): "
                    "robot stopped")
    return None


def stale(items, now_ros: int, now_steady: float, limit: float, sim_time: bool, future: bool = False,
          limit_name: str = "observation_timeout") -> str | None:
    """A reason if any ``(name, stamp, arrival)`` input is older than ``limit`` (``observation_timeout``) by ROS
    time or by wall time since its arrival; with ``future``, also if it is stamped that far ahead of the ROS clock
    (clocks that disagree). ``sim_time``: the node's clock, for the hint."""
    for name, stamp, arrival in items:
        age = (now_ros - stamp) * 1e-9
        wall = now_steady - arrival
        if age > limit or (future and age < -limit):
            hint = "" if sim_time or limit_name != "observation_timeout" else \
                " (with crowd_sim, which stamps with simulated time, run with -p use_sim_time:=true)"
            return (f"stale observation: {name} is {age:.3g} s old by its stamp (> {limit_name}="
                    f"{limit} s): robot stopped{hint}" if age > 0 else
                    f"{name} is stamped {-age:.3g} s in the future (clocks disagree): robot stopped")
        if wall > limit:
            return (f"stale observation: {name} arrived {wall:.3g} s ago (wall time, > {limit_name}="
                    f"{limit} s): robot stopped")
    return None


def humans_rule(h: Humans, now_ros: int, now_steady: float, observation_timeout: float, humans_timeout: float,
                sim_time: bool) -> tuple[str | None, bool]:
    """The rate trigger's "no one seen" vs "detector dead" rule for the latest cloud ``h``: (reason to stop, or None;
    nobody in view). A message, empty or not, proves the detector alive. Silence longer than ``humans_timeout``
    (by the cloud's stamp or since its arrival) stops the robot; a cloud older than ``observation_timeout`` within
    that silence is forgotten: nobody is in view."""
    item = [("/humans", h.stamp, h.arrival)]
    dead = stale(item, now_ros, now_steady, humans_timeout, sim_time, future=True, limit_name="humans_timeout")
    if dead is not None:
        return dead, False
    return None, stale(item, now_ros, now_steady, observation_timeout, sim_time) is not None


def robot_state(o: Odom, g: Goal, radius: float, v_pref: float, beep_range: float,
                heading: float = 0.0) -> np.ndarray:
    """The planner's robot state (10,) (``learn.robot_loop.robot_state``)."""
    return robot_loop.robot_state(o.pos, o.vel, g.xy, radius, v_pref, beep_range, heading)


def silence(answered_at: tuple[int, float] | None, now_ros: int, now_steady: float, limit: float) -> str | None:
    """The watchdog: after the latest reply at ``answered_at`` (ROS ns, steady s), a reason to stop the robot once
    no reply came for ``limit`` by ROS time or by wall time (None: the robot stands, or a reply is recent)."""
    if answered_at is None:
        return None
    ros_ns, steady = answered_at
    ros_silence = (now_ros - ros_ns) * 1e-9
    wall_silence = now_steady - steady
    if ros_silence <= limit and wall_silence <= limit:
        return None
    which = f"{wall_silence:.2f} s wall time" if wall_silence > limit else f"{ros_silence:.2f} s ROS time"
    return f"no observation for {which} (> observation_timeout={limit} s): robot stopped"
