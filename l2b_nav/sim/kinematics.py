"""Robot kinematics shared by the world and the planner's lookahead: per-step limits and the unicycle's exact arc.

Holonomic: the command is a map-frame velocity (vx, vy), clipped to v_pref; with ``accel_max`` > 0 its change
per step is clipped to accel_max * dt (the vector's length). Unicycle (differential drive, CrowdNav++'s
``agent.py``): the command is (v, omega) with 0 <= v <= v_pref (no reverse) and |omega| <= omega_max; with
``accel_max`` > 0, |v - v_prev| <= accel_max * dt, with ``angular_accel_max`` > 0, |omega - omega_prev| <=
angular_accel_max * dt; 0 = unlimited. Over a step the robot follows the exact arc of (v, omega); collisions and
d_t (Eq. 6-7) are measured along the arc's chord, at the chord's constant velocity (world and lookahead alike).
All functions broadcast over numpy arrays (the lookahead's (B, A)) and accept floats (the world).
"""
from __future__ import annotations

import numpy as np

from .config import EnvConfig

#: below this turn rate [rad/s] a step is a straight line (the arc's radius v / omega would overflow)
STRAIGHT = 1e-9


def wrap(theta):
    """An angle in [-pi, pi)."""
    return (theta + np.pi) % (2.0 * np.pi) - np.pi


def limit_unicycle(cfg: EnvConfig, v, omega, v_prev, omega_prev):
    """The command (v, omega) the robot executes after the speed, turn-rate and acceleration limits."""
    v = np.minimum(np.maximum(v, 0.0), cfg.v_pref)
    if cfg.accel_max > 0.0:
        dv = cfg.accel_max * cfg.time_step
        v = np.minimum(np.maximum(v, v_prev - dv), v_prev + dv)
    omega = np.minimum(np.maximum(omega, -cfg.omega_max), cfg.omega_max)
    if cfg.angular_accel_max > 0.0:
        dw = cfg.angular_accel_max * cfg.time_step
        omega = np.minimum(np.maximum(omega, omega_prev - dw), omega_prev + dw)
    return v, omega


def limit_holonomic_accel(cfg: EnvConfig, vx, vy, vx_prev, vy_prev):
    """A holonomic command (vx, vy), already within v_pref, whose change from (vx_prev, vy_prev) is scaled down to
    accel_max * dt (accel_max > 0 only)."""
    dx, dy = vx - vx_prev, vy - vy_prev
    norm = np.sqrt(dx * dx + dy * dy)
    scale = np.minimum(1.0, cfg.accel_max * cfg.time_step / np.maximum(norm, 1e-12))
    return vx_prev + dx * scale, vy_prev + dy * scale


def arc(x, y, theta, v, omega, dt: float):
    """(x', y', theta') after ``dt`` at speed v along heading theta turning at omega: the exact arc (a straight
    line when |omega| < STRAIGHT); theta' in [-pi, pi)."""
    theta2 = theta + omega * dt
    turning = np.abs(omega) >= STRAIGHT
    radius = v / np.where(turning, omega, 1.0)
    x2 = np.where(turning, x + radius * (np.sin(theta2) - np.sin(theta)), x + v * np.cos(theta) * dt)
    y2 = np.where(turning, y - radius * (np.cos(theta2) - np.cos(theta)), y + v * np.sin(theta) * dt)
    return x2, y2, wrap(theta2)


def heading_speed(robot: np.ndarray):
    """A unicycle's current speed v from robot states (..., 10): the velocity along the heading (the world and the
    policy node give v (cos theta, sin theta))."""
    theta = robot[..., 8]
    return robot[..., 2] * np.cos(theta) + robot[..., 3] * np.sin(theta)
