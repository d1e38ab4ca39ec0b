"""Environment configuration: one dataclass, validated, loadable from ``config/env.yaml``."""
from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import yaml

REACTIONS = ("gaussian", "evac", "steer")
BEEP_ZONES = ("front", "full")
KINEMATICS = ("holonomic", "unicycle")
MAX_HUMANS = 50
#: keys removed in issue 36, with the only value they may still have in a model's recorded env: R_s is scaled by
#: the time step (as CrowdNav scales discomfort), and the beep term's d_t is the centre distance (as Eq. 8-9)
RETIRED = {"rs_time_scaling": True, "beep_distance": "center"}


@dataclass(frozen=True)
class EnvConfig:
    """Every parameter of the crowd simulation; sources are in ``config/env.yaml``."""

    num_humans: int = 5
    time_step: float = 0.25
    time_limit: float = 25.0
    circle_radius: float = 4.0
    start_noise: float = 1.0
    human_radius: float = 0.3
    robot_radius: float = 0.3
    v_pref: float = 1.0
    human_v_pref: float = 1.0
    discomfort_dist: float = 0.2
    beep_range: float = 1.0
    alpha: float = 0.1
    collision_penalty: float = -0.25
    success_reward: float = 1.0
    beta: float = 0.2
    eta: float = 0.5
    reaction: str = "evac"
    compliance: float = 1.0
    escape_speed: float = 1.5
    beep_zone: str = "front"
    robot_visible: bool = False
    beep: bool = True
    neighbor_dist: float = 10.0
    max_neighbors: int = 10
    time_horizon: float = 5.0
    time_horizon_obst: float = 5.0
    rvo_radius_margin: float = 0.01
    kinematics: str = "holonomic"
    omega_max: float = 2.0
    accel_max: float = 0.0
    angular_accel_max: float = 0.0
    sensor_range: float = 0.0  # m; 0 (or inf) = unlimited
    fov: float = 360.0
    occlusion: bool = False
    position_noise: float = 0.0
    miss_rate: float = 0.0

    def __post_init__(self) -> None:
        _check_int(self, "num_humans", 0, MAX_HUMANS)
        _check_int(self, "max_neighbors", 1, 1000)
        for name in ("time_step", "time_limit", "circle_radius", "human_radius", "robot_radius",
                     "v_pref", "human_v_pref", "beep_range", "neighbor_dist", "time_horizon",
                     "time_horizon_obst", "escape_speed"):
            _check_float(self, name, lo=0.0, lo_open=True)
        for name in ("start_noise", "discomfort_dist", "alpha", "beta", "eta", "rvo_radius_margin"):
            _check_float(self, name, lo=0.0)
        _check_float(self, "collision_penalty", hi=0.0)
        _check_float(self, "compliance", lo=0.0, hi=1.0)
        _check_float(self, "success_reward", lo=0.0, lo_open=True)
        if self.time_step > self.t_lim:
            raise ValueError(f"time_step={self.time_step} must not exceed the time limit time_limit / v_pref = "
                             f"{self.t_lim:g} s")
        _check_choice(self, "reaction", REACTIONS)
        _check_choice(self, "beep_zone", BEEP_ZONES)
        _check_choice(self, "kinematics", KINEMATICS)
        _check_float(self, "omega_max", lo=0.0, lo_open=True)
        for name in ("accel_max", "angular_accel_max"):  # 0 = unlimited
            _check_float(self, name, lo=0.0)
        _check_sensing(self)
        for name in ("robot_visible", "beep", "occlusion"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name}={getattr(self, name)!r} must be true or false")

    @property
    def unicycle(self) -> bool:
        """The robot is a differential drive: command (v, omega), a heading (``sim.kinematics``)."""
        return self.kinematics == "unicycle"

    @property
    def ideal_sensor(self) -> bool:
        """The robot sees every pedestrian exactly, 360 degrees at any range (``sense.sensor``; every table before
        issue 39): its observation is the world's state, with no tracker in the loop."""
        return (self.sensor_range in (0.0, math.inf) and self.fov == 360.0 and not self.occlusion
                and self.position_noise == 0.0 and self.miss_rate == 0.0)

    @property
    def t_lim(self) -> float:
        """The episode's time limit [s]: ``time_limit`` is the limit of a robot at 1 m/s; it scales with the
        crossing's duration at the robot's speed, time_limit / v_pref (the paper robot: 25 s)."""
        return self.time_limit / self.v_pref

    def replace(self, **changes: Any) -> EnvConfig:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> EnvConfig:
        """From a mapping (a YAML file, a model's recorded env); a retired key is accepted at its only value."""
        data = dict(data)
        for name, only in RETIRED.items():
            value = data.pop(name, only)
            if value != only:
                raise ValueError(f"{name}={value!r} is invalid: this environment parameter was removed and is "
                                 f"always {only!r} now; drop it (git show efec798 has the variant)")
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"unknown environment parameter(s) {unknown}; known: {sorted(known)}")
        return cls(**dict(data))

    @classmethod
    def from_yaml(cls, path: str | Path, **overrides: Any) -> EnvConfig:
        data = yaml.safe_load(Path(path).read_text()) or {}
        data.update(overrides)
        return cls.from_dict(data)


def _check_int(cfg: EnvConfig, name: str, lo: int, hi: int) -> None:
    value = getattr(cfg, name)
    if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
        raise ValueError(f"{name}={value!r} is invalid: expected an integer in [{lo}, {hi}]")


def _check_float(cfg: EnvConfig, name: str, lo: float | None = None, hi: float | None = None,
                 lo_open: bool = False) -> None:
    value = getattr(cfg, name)
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    if ok and lo is not None:
        ok = value > lo if lo_open else value >= lo
    if ok and hi is not None:
        ok = value <= hi
    if not ok:
        lo_s = "" if lo is None else (f"> {lo}" if lo_open else f">= {lo}")
        hi_s = "" if hi is None else f"<= {hi}"
        rng = " and ".join(s for s in (lo_s, hi_s) if s)
        raise ValueError(f"{name}={value!r} is invalid: expected a finite number {rng}")
    object.__setattr__(cfg, name, float(value))


def _check_sensing(cfg: EnvConfig) -> None:
    """The sensing keys (``sense.sensor``): range >= 0 (0 or inf = unlimited), fov in (0, 360] degrees, noise
    sigma >= 0, miss rate in [0, 1)."""
    r = cfg.sensor_range
    if isinstance(r, bool) or not isinstance(r, (int, float)) or math.isnan(r) or r < 0.0:
        raise ValueError(f"sensor_range={r!r} is invalid: expected a range in m >= 0 (0 or inf = unlimited)")
    object.__setattr__(cfg, "sensor_range", float(r))
    fov = cfg.fov
    if isinstance(fov, bool) or not isinstance(fov, (int, float)) or not 0.0 < fov <= 360.0:
        raise ValueError(f"fov={fov!r} is invalid: expected a field of view in degrees in (0, 360] (360 = all around)")
    object.__setattr__(cfg, "fov", float(fov))
    _check_float(cfg, "position_noise", lo=0.0)
    m = cfg.miss_rate
    if isinstance(m, bool) or not isinstance(m, (int, float)) or not 0.0 <= m < 1.0:
        raise ValueError(f"miss_rate={m!r} is invalid: expected a probability per detection in [0, 1)")
    object.__setattr__(cfg, "miss_rate", float(m))


def _check_choice(cfg: EnvConfig, name: str, choices: tuple[str, ...]) -> None:
    value = getattr(cfg, name)
    if value not in choices:
        raise ValueError(f"{name}={value!r} is invalid: expected one of {list(choices)}")
