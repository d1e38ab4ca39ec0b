"""The robot the policy node drives: its profile, the acceleration limits on its commands, the goal test (no ROS).

:class:`RobotProfile` is what the node's parameters state (``kinematics``, ``robot_radius``, ``v_pref``,
``omega_max``, ``accel_max``, ``angular_accel_max``); :meth:`RobotProfile.check` refuses, with one line, a profile
that cannot be driven. A limit of 0 means none: the paper's robot changes its velocity at once (every default is
the paper's robot). ``learn.robot_loop.limit_holonomic`` and ``limit_unicycle`` (shared with ``eval --loop robot``)
bound the change of the command from one control period to the next; with no limits they return the command
unchanged, bit for bit.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from l2b_nav.sim.config import KINEMATICS


@dataclass(frozen=True)
class RobotProfile:
    """The stated robot: kinematics, radius [m], top speed [m/s] and limits (0 = none)."""

    kinematics: str = "holonomic"
    robot_radius: float = 0.3
    v_pref: float = 1.0
    omega_max: float = 0.0  # rad/s
    accel_max: float = 0.0  # m/s^2
    angular_accel_max: float = 0.0  # rad/s^2

    @classmethod
    def from_params(cls, p: dict) -> RobotProfile:
        return cls(**{name: p[name] for name in PROFILE_PARAMS})

    def check(self) -> None:
        """ValueError (one line naming the value and the fix) for an unknown kinematics or a negative limit."""
        if self.kinematics not in KINEMATICS:
            raise ValueError(f"kinematics={self.kinematics!r} is unknown: use one of {', '.join(KINEMATICS)}; the "
                             "robot does not move")
        for name in ("robot_radius", "v_pref"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name}={value!r} is invalid: expected a positive number; the robot does not move")
        for name in ("omega_max", "accel_max", "angular_accel_max"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{name}={value!r} is invalid: a limit is >= 0 (0 = no limit); the robot does not "
                                 "move")


PROFILE_PARAMS = tuple(RobotProfile.__dataclass_fields__)


def goal_reached(pos, goal, tolerance: float) -> bool:
    """Within ``tolerance`` of the goal: the paper's success test (distance < robot radius) at tolerance r."""
    return math.hypot(float(pos[0]) - float(goal[0]), float(pos[1]) - float(goal[1])) < tolerance

