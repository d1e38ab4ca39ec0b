"""Detections in the robot's body or sensor frame, placed in odometry's frame (no ROS, no TF in here).

tf2 has no pip wheel, so the policy node places a detector's output itself. :func:`frame_kind` sorts a cloud by
its ``frame_id``: odometry's ``header.frame_id`` (``world``: used as it is), the body frame (``base_frame`` or
odometry's ``child_frame_id``: ``body``) or ``sensor_frame`` (``sensor``); any other frame is unusable. A body or
sensor cloud is moved by the robot's pose at the cloud's stamp, interpolated in :class:`OdomHistory`, and by the
static sensor offset (``sensor_x``, ``sensor_y``, ``sensor_yaw``: the sensor's pose in the body frame):
``p_world = p_robot(t) + R(yaw(t)) (s_xy + R(sensor_yaw) p_sensor)`` (:func:`place`).
"""
from __future__ import annotations

import bisect
import math

import numpy as np

WORLD, BODY, SENSOR = "world", "body", "sensor"


class PlacementError(ValueError):
    """A cloud that the odometry history cannot place (one-line reason)."""


def frame_kind(frame: str, odom_frame: str | None, body_frames: tuple[str, ...], sensor_frame: str) -> str | None:
    """``world``, ``body`` or ``sensor`` for a cloud in ``frame``; None for a frame the node cannot place.
    Before any odometry (``odom_frame`` None) a frame that is not a body or sensor frame counts as ``world``."""
    if frame in body_frames:
        return BODY
    if sensor_frame and frame == sensor_frame:
        return SENSOR
    if odom_frame is None or frame == odom_frame:
        return WORLD
    return None


def place(xy: np.ndarray, pos: np.ndarray, yaw: float, offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
          ) -> np.ndarray:
    """Points (N, 2) in the sensor frame (offset (x, y, yaw) in the body frame; zero: the body frame) -> odometry's
    frame, the robot at ``pos`` with heading ``yaw``."""
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    sx, sy, syaw = offset
    body = _rotate(xy, syaw) + np.array([sx, sy])
    return _rotate(body, yaw) + np.asarray(pos, dtype=float)


def _rotate(xy: np.ndarray, angle: float) -> np.ndarray:
    if angle == 0.0:
        return xy.copy()
    c, s = math.cos(angle), math.sin(angle)
    return xy @ np.array([[c, s], [-s, c]])


class OdomHistory:
    """The robot's recent poses from odometry (stamps in ns), to place a cloud at its own stamp."""

    def __init__(self, span_s: float = 2.0):
        self.span_ns = int(span_s * 1e9)
        self.clear()

    def clear(self) -> None:
        self.stamps: list[int] = []
        self.poses: list[tuple[float, float, float, float, float, float]] = []  # x, y, yaw, vx, vy, omega

    def add(self, stamp: int, pos, yaw: float, vel, omega: float = 0.0) -> None:
        """Odometry at ``stamp``; one older than the newest kept restarts the history (a restarted source)."""
        if self.stamps and stamp <= self.stamps[-1]:
            if stamp == self.stamps[-1]:
                return
            self.clear()
        self.stamps.append(int(stamp))
        self.poses.append((float(pos[0]), float(pos[1]), float(yaw), float(vel[0]), float(vel[1]), float(omega)))
        cut = bisect.bisect_left(self.stamps, self.stamps[-1] - self.span_ns)
        if cut > 0:
            del self.stamps[:cut], self.poses[:cut]

    def pose_at(self, stamp: int, ahead_s: float) -> tuple[np.ndarray, float]:
        """The robot's (position, yaw) at ``stamp``: interpolated between the odometry around it, or moved on from
        the newest at its velocity and turn rate for at most ``ahead_s``; :class:`PlacementError` otherwise."""
        if not self.stamps:
            raise PlacementError("no odometry yet to place it")
        k = bisect.bisect_left(self.stamps, stamp)
        if k < len(self.stamps) and self.stamps[k] == stamp:
            x, y, yaw = self.poses[k][:3]
            return np.array([x, y]), yaw
        if k == len(self.stamps):
            dt = (stamp - self.stamps[-1]) * 1e-9
            if dt > ahead_s:
                raise PlacementError(f"stamped {dt:.3g} s after the newest odometry (> observation_timeout="
                                     f"{ahead_s:g} s)")
            x, y, yaw, vx, vy, omega = self.poses[-1]
            return np.array([x + vx * dt, y + vy * dt]), math.remainder(yaw + omega * dt, math.tau)
        if k == 0:
            raise PlacementError(f"stamped {(self.stamps[0] - stamp) * 1e-9:.3g} s before the oldest odometry kept")
        t0, t1 = self.stamps[k - 1], self.stamps[k]
        a = (stamp - t0) / (t1 - t0)
        x0, y0, yaw0 = self.poses[k - 1][:3]
        x1, y1, yaw1 = self.poses[k][:3]
        yaw = math.remainder(yaw0 + a * math.remainder(yaw1 - yaw0, math.tau), math.tau)
        return np.array([x0 + a * (x1 - x0), y0 + a * (y1 - y0)]), yaw
