"""The policy node's robot loop without ROS: what its ``rate`` trigger does at a control tick (issue 39).

At a tick at ``now`` the node takes the latest pedestrians and the latest odometry, moves the pedestrians forward
from their stamp to ``now`` at their velocities (:func:`predict`) and the robot from the odometry's stamp to ``now``
along the commands it sent since (:meth:`RateLoop.reckon`, dead reckoning), decides with the planner, and bounds the
command's change from the previous one by the robot's acceleration limits over one control period
(:func:`limit_holonomic`, :func:`limit_unicycle`). :class:`RateLoop` holds what one robot carries from tick to tick
(the stamp of the cloud it observed last, the command it sent last). A robot whose commands act a known delay
after they are sent (``RateLoop.delay_ns``, the node's ``actuation_delay``) is decided for the moment the command
acts: pedestrians and robot are moved forward to it. The policy node (``ros.policy_node``) and the
offline robot loop of ``eval --loop robot`` (``eval.robot_loop``) both decide through it, so they cannot drift.
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ..sense.tracking import prediction_margin
from ..sim.kinematics import arc

RECKON_STEP = 0.05  # s: dead reckoning's step where the robot has acceleration limits (a world substep)
HISTORY_NS = 2_000_000_000  # commands kept for dead reckoning: 2 s, beyond any observation_timeout that still decides
SLACK = 1e-9  # relative: a command the planner limited itself passes unchanged, whatever its rounding


def _toward(prev: float, cmd: float, step: float) -> float:
    """``cmd``, or ``prev`` moved by at most ``step`` towards it (``step`` 0: no limit)."""
    if step <= 0.0 or abs(cmd - prev) <= step * (1.0 + SLACK):
        return cmd
    return prev + math.copysign(step, cmd - prev)


def limit_holonomic(prev: tuple[float, float], cmd: tuple[float, float], dt: float,
                    accel_max: float) -> tuple[float, float]:
    """The velocity ``cmd`` (vx, vy) with its change from ``prev`` bounded to ``accel_max * dt`` in norm."""
    if accel_max <= 0.0:
        return cmd
    dx, dy = cmd[0] - prev[0], cmd[1] - prev[1]
    norm, step = math.hypot(dx, dy), accel_max * dt
    if norm <= step * (1.0 + SLACK):
        return cmd
    return prev[0] + dx * step / norm, prev[1] + dy * step / norm


def limit_unicycle(prev: tuple[float, float], cmd: tuple[float, float], dt: float, accel_max: float,
                   angular_accel_max: float, omega_max: float) -> tuple[float, float]:
    """The command ``cmd`` (v, omega): omega clipped to ``omega_max``, then each change from ``prev`` bounded by
    ``accel_max * dt`` and ``angular_accel_max * dt``."""
    v, w = cmd
    if omega_max > 0.0:
        w = max(-omega_max, min(omega_max, w))
    return _toward(prev[0], v, accel_max * dt), _toward(prev[1], w, angular_accel_max * dt)


def predict(states: np.ndarray, stamp_ns: int, now_ns: int, start_ns: int) -> tuple[np.ndarray, float]:
    """Pedestrians (N, 5) observed at ``stamp_ns`` moved forward to ``now_ns`` at their velocities (never backwards)
    and widened by the prediction's margin (``sense.tracking.prediction_margin``), and the episode time then [s]
    from ``start_ns`` (the goal's start)."""
    humans = states.copy()
    age = max(0.0, (now_ns - stamp_ns) * 1e-9)
    humans[:, :2] += humans[:, 2:4] * age
    humans[:, 4] += prediction_margin(age)
    return humans, max(0.0, (now_ns - start_ns) * 1e-9)


def robot_state(pos, vel, goal_xy, radius: float, v_pref: float, beep_range: float,
                heading: float = 0.0) -> np.ndarray:
    """The planner's robot state (10,): px, py, vx, vy, radius, gx, gy, v_pref, heading (0 for a holonomic
    robot, the odometry yaw for a unicycle), beep range."""
    return np.array([pos[0], pos[1], vel[0], vel[1], radius, goal_xy[0], goal_xy[1], v_pref, heading, beep_range])


class TickInputs(NamedTuple):
    """What the planner decides on at a tick: ``Planner.decide(robot, humans, t, ids, observe, omega=omega)``."""
    robot: np.ndarray
    humans: np.ndarray
    t: float
    ids: np.ndarray | None
    observe: bool  # the cloud is new since the last tick (only then the planner scores responses to its beep)
    omega: float  # a unicycle's turn rate now (odometry's angular.z); 0 for a holonomic robot


class RateLoop:
    """One robot's ``rate`` trigger between ticks. ``profile``: the robot (``kinematics``, ``robot_radius``,
    ``v_pref``, ``omega_max``, ``accel_max``, ``angular_accel_max``: the node's ``motion.RobotProfile`` or an
    ``EnvConfig``); ``period``: the control period [s]; ``beep_range``: the model's r_b."""

    def __init__(self, profile, period: float, beep_range: float):
        self.profile, self.period, self.beep_range = profile, float(period), float(beep_range)
        self.last_cmd = (0.0, 0.0)  # the latest command sent (world vx, vy; unicycle v, omega): the limiter's start
        self.observed_stamp: int | None = None  # stamp [ns] of the latest cloud the planner observed
        self.history: list[tuple[int, tuple[float, float]]] = []  # (time it acts [ns], command), oldest first
        self.delay_ns = 0  # actuation delay [ns]: a command sent at t acts from t + delay_ns (the node's parameter)
        self._last_sent_ns = -(1 << 62)  # when the latest command was sent [ns]

    @property
    def unicycle(self) -> bool:
        return self.profile.kinematics == "unicycle"

    def inputs(self, h, o, g, now_ns: int) -> TickInputs:
        """The decision's inputs at ``now_ns`` from the latest pedestrians ``h`` (``states``, ``stamp``, ``ids``),
        odometry ``o`` (``pos``, ``vel``, ``yaw``, ``omega``) and goal ``g`` (``xy``, ``start``); stamps in ns. The
        cloud counts as observed from now on."""
        inp = self.peek(h, o, g, now_ns)
        self.observed_stamp = h.stamp
        return inp

    def peek(self, h, o, g, now_ns: int) -> TickInputs:
        """:meth:`inputs` without marking the cloud observed (the node's prewarm scores the next tick's inputs).
        With an actuation delay the inputs are those of the moment the tick's command acts, ``now_ns + delay_ns``."""
        acts = now_ns + self.delay_ns
        humans, t = predict(h.states, h.stamp, acts, g.start)
        observe = h.stamp != self.observed_stamp
        pos, vel, yaw, omega = self.reckon(o, acts)
        heading = yaw if self.unicycle else 0.0  # a holonomic robot's heading is 0
        robot = robot_state(pos, vel, g.xy, self.profile.robot_radius, self.profile.v_pref, self.beep_range, heading)
        return TickInputs(robot, humans, t, h.ids, observe, omega if self.unicycle else 0.0)

    def reckon(self, o, now_ns: int) -> tuple[np.ndarray, np.ndarray, float, float]:
        """The robot at ``now_ns`` (position, world velocity, yaw, turn rate) from odometry ``o`` at its stamp: it
        moves on at the odometry's own motion until the first command acting at or after that stamp, then along each
        command sent (a unicycle on its exact arcs). A robot with acceleration limits reaches each command at them,
        from the odometry's velocity on towards the command acting at the stamp. Odometry as new as ``now_ns`` is
        taken as it is."""
        pos, vel, yaw, omega = np.array(o.pos, float), np.array(o.vel, float), float(o.yaw), float(o.omega)
        if now_ns <= o.stamp:
            return pos, vel, yaw, omega
        if self.unicycle:
            v = float(vel[0] * math.cos(yaw) + vel[1] * math.sin(yaw))  # the speed along the heading
            segments, cmd = [], (v, omega)
        else:
            segments, cmd = [], (float(vel[0]), float(vel[1]))
        t, start, acting = o.stamp, cmd, None  # acting: the latest command that acts before the stamp
        for acts_ns, c in self.history:
            if acts_ns < o.stamp:
                acting = c
                continue
            if acts_ns >= now_ns:
                break
            segments.append((cmd, (acts_ns - t) * 1e-9))
            t, cmd = acts_ns, c
        segments.append((cmd, (now_ns - t) * 1e-9))
        pr = self.profile
        if pr.accel_max > 0.0 or (self.unicycle and pr.angular_accel_max > 0.0):
            if acting is not None:  # a ramp under way at the stamp goes on towards that command
                segments[0] = (acting, segments[0][1])
            segments, cmd = self._ramped(segments, start)  # from the odometry's own velocity
        x, y = float(pos[0]), float(pos[1])
        for c, dt in segments:
            if self.unicycle:
                x, y, yaw = (float(z) for z in arc(x, y, yaw, c[0], c[1], dt))
            else:
                x, y = x + c[0] * dt, y + c[1] * dt
        if self.unicycle:
            vel, omega = np.array((cmd[0] * math.cos(yaw), cmd[0] * math.sin(yaw))), float(cmd[1])
        else:
            vel = np.array(cmd, float)
        return np.array((x, y)), vel, yaw, omega

    def _ramped(self, segments: list, start: tuple[float, float]) -> tuple[list, tuple[float, float]]:
        """``segments`` (command, seconds) as the robot drives them from velocity ``start``: it reaches each command
        at its acceleration limits, in :data:`RECKON_STEP` steps (crowd_sim's and the robot loop's substeps); the
        velocity at the end."""
        pr, out, cur = self.profile, [], start
        for c, dt in segments:
            while dt > 1e-12:
                h = min(RECKON_STEP, dt)
                cur = limit_unicycle(cur, c, h, pr.accel_max, pr.angular_accel_max, 0.0) if self.unicycle \
                    else limit_holonomic(cur, c, h, pr.accel_max)
                out.append((cur, h))
                dt -= h
        return out, cur

    def command(self, d) -> tuple[float, float]:
        """Decision ``d``'s command within the robot's limits over one period: world (vx, vy) for a holonomic
        robot, (v, omega) for a unicycle."""
        pr = self.profile
        if self.unicycle:
            v, w = d.command("unicycle")
            return limit_unicycle(self.last_cmd, (float(v), float(w)), self.period, pr.accel_max,
                                  pr.angular_accel_max, pr.omega_max)
        return limit_holonomic(self.last_cmd, (float(d.vx), float(d.vy)), self.period, pr.accel_max)

    def sent(self, command: tuple[float, float], now_ns: int | None = None) -> None:
        """``command`` went out at ``now_ns`` (a decision's or a stop): the next limit starts from it, and dead
        reckoning (:meth:`reckon`) follows it from ``now_ns + delay_ns`` on (``now_ns`` None: not recorded)."""
        self.last_cmd = command
        if now_ns is None:
            return
        acts = int(now_ns) + self.delay_ns
        if now_ns < self._last_sent_ns:  # time went back (a restarted simulator): start over
            self.history.clear()
        self._last_sent_ns = int(now_ns)
        self.history.append((acts, (float(command[0]), float(command[1]))))
        while len(self.history) > 1 and self.history[1][0] <= now_ns - HISTORY_NS:
            self.history.pop(0)
