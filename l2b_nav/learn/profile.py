"""What robot a model covers (issue 38): its kinematics, radius and speed ranges, and turn/acceleration limits.

A model's metadata key ``profile`` records it (``train`` writes :func:`profile_of` of its environment); a model
that records none covers the paper's robot only (:data:`PAPER`). :func:`check` refuses, with one line, a robot the
model does not cover. Limits: a robot covers a model's limit if it can do at least as much (the model's plan stays
executable and the planner keeps the model's limit); a model trained with a limit of 0 (unlimited) needs a robot
with none. ROS-free: the policy node calls :func:`check` with its robot parameters.
"""
from __future__ import annotations

from ..sim.config import EnvConfig

#: the profile of a model that records none: the paper's robot (holonomic disc, 0.3 m, 1 m/s, no limits)
PAPER = {"kinematics": "holonomic", "robot_radius": [0.3, 0.3], "v_pref": [1.0, 1.0], "omega_max": None,
         "accel_max": 0.0, "angular_accel_max": 0.0}
LIMITS = ("omega_max", "accel_max", "angular_accel_max")
TOL = 1e-9


def profile_of(cfg: EnvConfig) -> dict:
    """The profile a model trained in ``cfg`` records: radius and speed as [lo, hi] ranges (both ``cfg``'s value:
    every model is trained for one robot); omega_max is None for a holonomic robot."""
    unicycle = cfg.unicycle
    return {"kinematics": cfg.kinematics,
            "robot_radius": [float(cfg.robot_radius)] * 2, "v_pref": [float(cfg.v_pref)] * 2,
            "omega_max": cfg.omega_max if unicycle else None, "accel_max": cfg.accel_max,
            "angular_accel_max": cfg.angular_accel_max if unicycle else 0.0}


def profile(meta: dict) -> dict:
    """A model's recorded profile, or :data:`PAPER` when it records none."""
    return dict(meta.get("profile") or PAPER)


def check(meta: dict, kinematics: str | None = None, robot_radius: float | None = None, v_pref: float | None = None,
          omega_max: float | None = None, accel_max: float | None = None, angular_accel_max: float | None = None,
          name: str = "the model") -> None:
    """ValueError (one line) when the model of ``meta`` does not cover the robot stated here (None: not stated).
    Limits are the robot's, 0 = unlimited."""
    p = profile(meta)
    fix = "use a model trained for this robot (docs/training.md, profiles) or state the robot it was trained for"
    if kinematics is not None and kinematics != p["kinematics"]:
        raise ValueError(f"{name} does not cover this robot: kinematics={kinematics!r}, but it was trained for "
                         f"{p['kinematics']!r}; {fix}")
    for key, value, unit in (("robot_radius", robot_radius, "m"), ("v_pref", v_pref, "m/s")):
        lo, hi = p[key]
        if value is not None and not lo - TOL <= float(value) <= hi + TOL:
            span = f"{lo:g} {unit}" if lo == hi else f"[{lo:g}, {hi:g}] {unit}"
            raise ValueError(f"{name} does not cover this robot: {key}={float(value):g} {unit}, but it was trained "
                             f"for {span}; {fix}")
    for key, value in (("omega_max", omega_max), ("accel_max", accel_max), ("angular_accel_max", angular_accel_max)):
        model = p.get(key)
        if value is None or model is None:
            continue
        value, model = float(value), float(model)
        if value < 0.0:
            raise ValueError(f"{key}={value:g} is invalid: expected a limit >= 0 (0 = unlimited)")
        if model == 0.0 and value > 0.0:
            raise ValueError(f"{name} does not cover this robot: {key}={value:g}, but it was trained without that "
                             f"limit (0 = unlimited): its plans may need more; {fix}")
        if model > 0.0 and 0.0 < value < model - TOL:
            raise ValueError(f"{name} does not cover this robot: {key}={value:g} is below the {model:g} it was "
                             f"trained for; {fix}")
