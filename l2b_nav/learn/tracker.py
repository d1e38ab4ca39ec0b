"""A holonomic policy on a differential drive (issue 38's baseline): its velocity command tracked by a unicycle.

The heading is steered at the commanded direction at up to omega_max (reaching it within the step where it can),
and the speed is the commanded speed times the cosine of the heading error, clipped at 0 (no reverse). This is
what a holonomic model does on a real differential-drive base behind a simple tracker; ``eval --env-set
kinematics=unicycle`` with a holonomic model measures it (``eval.cli``).
"""
from __future__ import annotations

import math

import numpy as np

from ..sim.config import EnvConfig
from ..sim.kinematics import wrap
from .planner import Decision


def track(cfg: EnvConfig, vx: float, vy: float, theta: float) -> tuple[float, float]:
    """(v, omega) of a unicycle at heading ``theta`` tracking the map-frame velocity (vx, vy)."""
    speed = math.hypot(vx, vy)
    if speed < 1e-9:
        return 0.0, 0.0
    error = float(wrap(math.atan2(vy, vx) - theta))
    omega = min(max(error / cfg.time_step, -cfg.omega_max), cfg.omega_max)
    return speed * max(math.cos(error), 0.0), omega


class TrackedPlanner:
    """A holonomic decision maker (``Planner``) whose decisions drive a unicycle through :func:`track`; every other
    attribute is the wrapped planner's. ``world_cfg``: the unicycle's limits (kinematics, omega_max, ...)."""

    def __init__(self, planner, world_cfg: EnvConfig):
        if planner.env_cfg.unicycle:
            raise ValueError("TrackedPlanner drives a holonomic planner; this one is already a unicycle model")
        self.planner, self.world_cfg = planner, world_cfg

    def __getattr__(self, name):
        if "planner" not in self.__dict__:  # (copy, pickle: before __init__)
            raise AttributeError(name)
        return getattr(self.__dict__["planner"], name)

    def decide(self, robot_state: np.ndarray, humans: np.ndarray, t: float = 0.0, ids=None, observe: bool = True,
               record: bool = True, omega: float = 0.0) -> Decision:
        """The wrapped planner's decision on this observation, as the unicycle command that tracks it."""
        d = self.planner.decide(robot_state, humans, t, ids, observe, record)
        theta = float(np.asarray(robot_state, dtype=float).reshape(-1)[8])
        v, w = track(self.world_cfg, d.vx, d.vy, theta)
        return Decision(v * math.cos(theta), v * math.sin(theta), d.beep, d.action, v, w)
