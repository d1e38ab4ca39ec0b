"""ROS parameter helpers: declare typed parameters with descriptors and ranges, reject bad ones clearly.

Every environment parameter of :class:`l2b_nav.sim.EnvConfig` becomes a crowd_sim parameter of the
same name. Defaults come from ``config/crowd_sim.yaml`` (the file that also works as ``--params-file``);
the built-in values below are used only when that file cannot be found.

The specifications are plain data: ROS (``rcl_interfaces``, ``rclpy``) is imported only by
:meth:`Spec.descriptor` and :func:`declare`, so the policy node's ROS-free parts can check values with
them.
"""
from __future__ import annotations

import math
import sys
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import yaml

from l2b_nav.learn.handover import TRUSTING_MODEL
from l2b_nav.learn.progress import DEPLOYED_TIEBREAK, DEPLOYED_WINDOW, FREE_RADIUS
from l2b_nav.learn.progress import summary as guard_summary
from l2b_nav.learn.site import SITE_TRUST, SITE_WINDOW
from l2b_nav.sim.config import BEEP_ZONES, KINEMATICS, MAX_HUMANS, REACTIONS, EnvConfig

PACKAGE = "l2b_nav"


class ParameterError(ValueError):
    """A parameter given to a node is of the wrong type or out of range (one clear line)."""


@dataclass(frozen=True)
class Spec:
    """One ROS parameter: type, description, range (inclusive) or choices."""

    type: type
    description: str
    lo: float | None = None
    hi: float | None = None
    choices: tuple[str, ...] = ()

    def descriptor(self, name: str, read_only: bool = False):
        """The ``rcl_interfaces/ParameterDescriptor``: type, description, range or choices, read-only."""
        from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType

        d = ParameterDescriptor(name=name, description=self.description, read_only=read_only)
        if self.type is bool:
            d.type = ParameterType.PARAMETER_BOOL
        elif self.type is int:
            d.type = ParameterType.PARAMETER_INTEGER
            if self.lo is not None:
                d.integer_range = [IntegerRange(from_value=int(self.lo), to_value=int(self.hi), step=1)]
        elif self.type is float:
            d.type = ParameterType.PARAMETER_DOUBLE
            if self.lo is not None:
                d.floating_point_range = [FloatingPointRange(from_value=float(self.lo), to_value=float(self.hi),
                                                             step=0.0)]
        else:
            d.type = ParameterType.PARAMETER_STRING
        if self.choices:
            d.additional_constraints = "one of: " + ", ".join(self.choices)
        elif self.lo is not None:
            d.additional_constraints = f"{self.type.__name__} in [{self.lo}, {self.hi}]"
        return d

    def expected(self, hint: bool = True) -> str:
        if self.choices:
            return "one of " + ", ".join(repr(c) for c in self.choices)
        kind = {bool: "true or false", int: "an integer", float: "a floating-point number" +
                (" (write 1.0, not 1)" if hint else ""), str: "a string"}[self.type]
        return kind + (f" in [{self.lo}, {self.hi}]" if self.lo is not None else "")

    def check(self, name: str, value: Any) -> Any:
        """The value if it has the right type, range and choice; else :class:`ParameterError`."""
        ok = isinstance(value, self.type) and not (self.type is not bool and isinstance(value, bool))
        if ok and self.lo is not None:
            ok = self.lo <= value <= self.hi
        if ok and self.choices:
            ok = value in self.choices
        if not ok:
            raise ParameterError(f"parameter {name}={value!r} is invalid: expected {self.expected()}")
        return value


#: Environment parameters (names and meaning of l2b_nav.sim.EnvConfig; sources in config/env.yaml).
ENV_SPECS: dict[str, Spec] = {
    "num_humans": Spec(int, "number of pedestrians N (paper: 5, 10, 15, 20)", 0, MAX_HUMANS),
    "time_step": Spec(float, "simulation and control period [s] (CrowdNav 0.25)", 0.01, 1.0),
    "time_limit": Spec(float, "episode time limit t_lim [s], Eq. (6)", 0.25, 600.0),
    "circle_radius": Spec(float, "circle-crossing radius [m] (paper 4.0)", 0.5, 50.0),
    "start_noise": Spec(float, "start/goal noise factor U[-0.5,0.5)*v_pref*start_noise per axis", 0.0, 5.0),
    "human_radius": Spec(float, "pedestrian radius [m] (paper 0.3)", 0.05, 2.0),
    "robot_radius": Spec(float, "robot radius r_c [m] (paper 0.3)", 0.05, 2.0),
    "v_pref": Spec(float, "robot preferred (= maximum) speed [m/s]; faster commands are clipped", 0.05, 5.0),
    "human_v_pref": Spec(float, "pedestrians' ORCA maximum speed [m/s]", 0.05, 5.0),
    "discomfort_dist": Spec(float, "discomfort distance d_disc [m], Eq. (7)", 0.0, 2.0),
    "beep_range": Spec(float, "beep radius r_b [m], Eq. (7)-(9)", 0.05, 10.0),
    "alpha": Spec(float, "decay of the goal reward, Eq. (6)", 0.0, 1.0),
    "collision_penalty": Spec(float, "reward R_e on collision, Eq. (6)", -10.0, 0.0),
    "success_reward": Spec(float, "reward R_e at the goal before decay, Eq. (6)", 0.01, 10.0),
    "beta": Spec(float, "path-clearing (beep) penalty factor of the reward, Eq. (7)", 0.0, 10.0),
    "eta": Spec(float, "discomfort penalty factor of the reward, Eq. (7)", 0.0, 10.0),
    "reaction": Spec(str, "beep reaction: gaussian = Eq. (8)-(9); evac = authors' ERVO push (after ORCA, "
                          "unclipped); steer = push added to the preferred velocity before ORCA", choices=REACTIONS),
    "compliance": Spec(float, "probability that a pedestrian reacts to beeps at all (drawn per episode from the "
                              "case seed; 1.0 = everyone, the paper's world)", 0.0, 1.0),
    "escape_speed": Spec(float, "reaction steer: speed cap [m/s] of a beeped pedestrian for that step", 0.05, 5.0),
    "beep_zone": Spec(str, "front = half-disc ahead of the robot (Fig. 3); full = whole disc", choices=BEEP_ZONES),
    "robot_visible": Spec(bool, "pedestrians avoid the robot (false in CrowdNav's published results)"),
    "beep": Spec(bool, "beeps are effective (L2B-SARL); false = beeps are ignored (SARL world)"),
    "neighbor_dist": Spec(float, "ORCA neighbour distance [m]", 0.1, 100.0),
    "max_neighbors": Spec(int, "ORCA maximum neighbours", 1, 1000),
    "time_horizon": Spec(float, "ORCA time horizon [s]", 0.1, 100.0),
    "time_horizon_obst": Spec(float, "ORCA obstacle time horizon [s]", 0.1, 100.0),
    "rvo_radius_margin": Spec(float, "radius margin added inside RVO2 [m]", 0.0, 1.0),
    "kinematics": Spec(str, "holonomic = velocity (vx, vy) set instantly; unicycle = differential drive "
                            "(linear.x, angular.z), exact arcs (sim.kinematics)", choices=KINEMATICS),
    "omega_max": Spec(float, "unicycle turn-rate limit [rad/s]", 0.01, 20.0),
    "accel_max": Spec(float, "limit of the speed change [m/s^2], 0 = unlimited", 0.0, 100.0),
    "angular_accel_max": Spec(float, "unicycle limit of the turn-rate change [rad/s^2], 0 = unlimited", 0.0, 1000.0),
    "sensor_range": Spec(float, "people sensor range [m] from the robot's centre, 0 = unlimited (sense.sensor)",
                         0.0, 1000.0),
    "fov": Spec(float, "people sensor field of view [deg] around the heading (holonomic: the direction of motion, "
                       "towards the goal at rest); 360 = all around", 1e-3, 360.0),
    "occlusion": Spec(bool, "a pedestrian whose centre bearing a nearer one covers is hidden (a 2D lidar)"),
    "position_noise": Spec(float, "detection noise sigma [m] per axis", 0.0, 10.0),
    "miss_rate": Spec(float, "probability that a detection is missed per frame", 0.0, 0.999),
}
assert set(ENV_SPECS) == {f.name for f in fields(EnvConfig)}, "ENV_SPECS out of sync with EnvConfig"

MODES = ("lockstep", "realtime")

#: crowd_sim's own parameters (besides the environment).
SIM_SPECS: dict[str, Spec] = {
    "mode": Spec(str, "lockstep: step once the command and beep for the last observation arrived "
                      "(deterministic); realtime: step on a timer at real_time_factor / time_step Hz",
                 choices=MODES),
    "real_time_factor": Spec(float, "realtime mode: simulated seconds per wall-clock second", 0.01, 1000.0),
    "episodes": Spec(int, "episodes to run, then idle (0 = run forever)", 0, 10_000_000),
    "first_case": Spec(int, "test-case index of the first episode (test seed stream, as the evaluator)",
                       0, 2**31 - 1),
    "cmd_timeout": Spec(float, "wall-clock seconds: realtime: older commands stop the robot; lockstep: wait "
                               "this long for /cmd_vel and /beep, then step with a stop and warn", 0.01, 600.0),
    "frame_id": Spec(str, "fixed frame of all published poses"),
    "plots_dir": Spec(str, "if not empty, write a trajectory figure per episode into this folder"),
    "cmd_vel_frame": Spec(str, "frame of /cmd_vel linear.x/y: body = the robot's (REP 103, rotated by the "
                               "robot's yaw), world = frame_id", choices=("body", "world")),
    "substeps": Spec(int, "realtime mode: world steps per time_step (the crowd and the robot move in finer "
                          "steps with the latest command; a beep lasts one time_step); lockstep ignores it", 1, 100),
    "cmd_vel_stamped": Spec(bool, "subscribe /cmd_vel as geometry_msgs/TwistStamped instead of Twist (as the policy's "
                                  "cmd_vel_stamped); set at start"),
    "cmd_latency": Spec(float, "realtime mode: each /cmd_vel and /beep applies this many wall seconds after it "
                               "arrived (a robot's command pipeline); 0 = on arrival", 0.0, 5.0),
}

POLICIES = ("l2b_sarl", "sarl")

TRIGGERS = ("auto", "stamp", "rate")
CMD_FRAMES = ("body", "world")
HUMANS_TYPES = ("PointCloud2", "PoseArray")

POLICY_SPECS: dict[str, Spec] = {
    "policy": Spec(str, "l2b_sarl (17 actions, may beep) or sarl (9 actions); changes load the model live",
                   choices=POLICIES),
    "beta": Spec(float, "path-clearing penalty the bundled model was trained with (picks the model; changes "
                        "load it live)", 0.1, 0.4),
    "model_path": Spec(str, "model file (.pt) to load instead of the bundled one; empty = bundled; changes "
                            "load it live"),
    "num_threads": Spec(int, "torch intra-op threads for the value network", 1, 64),
    "observation_timeout": Spec(float, "observations older than this [s, ROS time and wall time since "
                                       "arrival] are stale, and silence this long stops the robot", 0.01, 600.0),
    "latency_report_period": Spec(float, "log decision latency p50/p99 every this many seconds (wall)",
                                  0.5, 3600.0),
    "trigger": Spec(str, "what triggers a decision: stamp = each stamp that /humans and /odom share (crowd_sim, "
                         "lockstep); rate = a timer at control_rate from the latest of each (a robot); auto = "
                         "stamp while on simulated time (use_sim_time), else rate", choices=TRIGGERS),
    "control_rate": Spec(float, "decisions per second with trigger rate [Hz, ROS time]; 0 = 1 / time_step of "
                                "the model", 0.0, 1000.0),
    "prewarm": Spec(float, "trigger rate: this many seconds before each control tick the planner scores the "
                           "latest inputs once and discards the result, so the tick's decision finds its code "
                           "and data in the CPU caches (one more planner call per tick, about 1 % of a core at "
                           "4 Hz) [s, ROS time]; 0 = off",
                    0.0, 0.05),
    "cmd_vel_frame": Spec(str, "frame of /cmd_vel linear.x/y: body = the robot's (REP 103, world velocity "
                               "rotated by the odometry yaw), world = /odom's header.frame_id", choices=CMD_FRAMES),
    "default_human_radius": Spec(float, "radius [m] of pedestrians in a /humans cloud without a radius field",
                                 0.05, 2.0),
    "max_human_speed": Spec(float, "clouds without vx, vy: fastest plausible pedestrian [m/s] (associates "
                                   "detections between clouds)", 0.1, 10.0),
    "actuation_delay": Spec(float, "rate trigger: seconds from publishing cmd_vel to the robot acting on it (its "
                                   "drivers' latency, crowd_sim's cmd_latency): each tick decides for the moment its "
                                   "command acts, pedestrians and robot moved forward to it; 0 = at once", 0.0, 1.0),
    "detection_noise": Spec(float, "standard deviation [m per axis] of the detector's positions "
                                   "(l2b_nav.sense.tracking): > 0 tracks clouds without vx, vy with a "
                                   "constant-velocity Kalman filter and widens every pedestrian by 3 sigma; "
                                   "0 = exact detections (finite differences, no margin)", 0.0, 0.5),
    "stall_window": Spec(float, f"freezing-robot guard [s, ROS time] (l2b_nav.learn.progress): {guard_summary()}; "
                                f"0 = off; the default {DEPLOYED_WINDOW:g} is the deployed window "
                                "(learn.progress.DEPLOYED_WINDOW)", 0.0, 60.0),
    "goal_tiebreak": Spec(float, f"goal tie-break [value margin] (l2b_nav.learn.progress): where no pedestrian is "
                                 f"within {FREE_RADIUS:g} m, take the action nearest the goal among those scoring "
                                 f"within this margin of the best; 0 = off; the default {DEPLOYED_TIEBREAK:g} is the "
                                 "deployed margin (learn.progress.DEPLOYED_TIEBREAK)", 0.0, 1.0),
    "site_memory": Spec(bool, "remember over the goals whether this site's crowd obeys beeps (l2b_nav.learn.site): "
                              f"the site is trusted once the 95 % Wilson lower bound of the responsive share of its "
                              f"newest {SITE_WINDOW} observed pedestrians reaches {SITE_TRUST:g}, distrusted once the "
                              "upper bound is below it; a trusted site starts each goal with the bundled beep-trusting "
                              f"model ({TRUSTING_MODEL}), a distrusted one with the loaded model alone, an unknown one "
                              "hands over within the goal once two pedestrians were seen to respond "
                              "(l2b_nav.learn.handover, no probing beeps); false = the loaded model alone; "
                              "L2B-SARL only; set at start"),
    "site_memory_file": Spec(str, "site_memory: a JSON file that keeps the site's memory across restarts (read at "
                                  "start if it exists, written after every goal); empty = this process only; set "
                                  "at start"),
    "cmd_vel_stamped": Spec(bool, "publish /cmd_vel as geometry_msgs/TwistStamped (header: the time the command was "
                                  "decided for, frame base_frame) instead of Twist; set at start"),
    "base_frame": Spec(str, "header.frame_id of a TwistStamped /cmd_vel with cmd_vel_frame body (world: /odom's "
                            "header.frame_id)"),
    "goal_tolerance": Spec(float, "the goal is reached within this distance [m]: the robot stops, goal_status says "
                                  "reached; 0 = robot_radius (the paper's success test)", 0.0, 10.0),
    "kinematics": Spec(str, "the robot's kinematics: holonomic (linear.x, linear.y) or unicycle (differential drive: "
                            "linear.x, angular.z); the model must cover it; set at start", choices=KINEMATICS),
    "robot_radius": Spec(float, "the robot's radius r_c [m] (paper 0.3); the model must cover it; set at start",
                         0.05, 2.0),
    "v_pref": Spec(float, "the robot's top speed [m/s] (paper 1.0); the model must cover it; set at start", 0.05, 5.0),
    "omega_max": Spec(float, "unicycle: the robot's top turn rate [rad/s]; 0 = no limit; set at start", 0.0, 100.0),
    "accel_max": Spec(float, "the robot's linear acceleration limit [m/s^2]: each command differs from the previous "
                             "by at most accel_max / control_rate; 0 = no limit (the paper's robot); set at start",
                      0.0, 100.0),
    "angular_accel_max": Spec(float, "unicycle: the robot's angular acceleration limit [rad/s^2]; 0 = no limit; set "
                                     "at start", 0.0, 1000.0),
    "humans_type": Spec(str, "message type of the humans topic: PointCloud2 (crowd_sim, a tracker's cloud) or "
                             "PoseArray (a people detector such as DR-SPAAM: positions only, the node tracks them); "
                             "set at start",
                        choices=HUMANS_TYPES),
    "humans_timeout": Spec(float, "trigger rate: silence on humans (no message, empty or not) longer than this [s, ROS "
                                  "time and wall time] means the detector is dead and stops the robot; a cloud older "
                                  "than observation_timeout within this silence means nobody is in view; 0 = "
                                  "observation_timeout", 0.0, 3600.0),
    "sensor_frame": Spec(str, "frame_id of detections in the sensor's own frame (e.g. laser), placed with the odometry "
                              "at their stamp and the offset sensor_x, sensor_y, sensor_yaw; empty = none (clouds in "
                              "base_frame or odometry's child_frame_id are placed with a zero offset)"),
    "sensor_x": Spec(float, "the sensor's x in the body frame [m] (forward)", -10.0, 10.0),
    "sensor_y": Spec(float, "the sensor's y in the body frame [m] (left)", -10.0, 10.0),
    "sensor_yaw": Spec(float, "the sensor's yaw in the body frame [rad]", -math.pi, math.pi),
}

BUILTIN_SIM_DEFAULTS = {"mode": "lockstep", "real_time_factor": 1.0, "episodes": 0, "first_case": 0,
                        "cmd_timeout": 2.0, "frame_id": "map", "plots_dir": "", "cmd_vel_frame": "body",
                        "substeps": 1, "cmd_vel_stamped": False, "cmd_latency": 0.0}
BUILTIN_POLICY_DEFAULTS = {"policy": "l2b_sarl", "beta": 0.2, "model_path": "", "num_threads": 1,
                           "observation_timeout": 1.0, "latency_report_period": 30.0, "trigger": "auto",
                           "control_rate": 0.0, "prewarm": 0.005, "cmd_vel_frame": "body", "default_human_radius": 0.3,
                           "max_human_speed": 2.0, "detection_noise": 0.0, "actuation_delay": 0.0,
                           "stall_window": DEPLOYED_WINDOW,
                           "goal_tiebreak": DEPLOYED_TIEBREAK, "site_memory": False, "site_memory_file": "",
                           "cmd_vel_stamped": False, "base_frame": "base_link", "goal_tolerance": 0.0,
                           "kinematics": "holonomic", "robot_radius": 0.3, "v_pref": 1.0, "omega_max": 0.0,
                           "accel_max": 0.0, "angular_accel_max": 0.0, "humans_type": "PointCloud2",
                           "humans_timeout": 0.0, "sensor_frame": "", "sensor_x": 0.0, "sensor_y": 0.0,
                           "sensor_yaw": 0.0}


def find_config(filename: str) -> Path | None:
    """``config/<filename>`` of the source tree, of a colcon/pip install prefix, or of the ament index."""
    candidates = [Path(__file__).resolve().parents[2] / "config" / filename,
                  Path(sys.prefix) / "share" / PACKAGE / "config" / filename]
    try:
        from ament_index_python.packages import get_package_share_directory
        candidates.append(Path(get_package_share_directory(PACKAGE)) / "config" / filename)
    except Exception:  # not in an ament index (pip route, or AMENT_PREFIX_PATH unset)
        pass
    for path in candidates:
        if path.is_file():
            return path
    return None


def read_params_file(path: str | Path, node_name: str) -> dict[str, Any]:
    """The ``<node_name>: ros__parameters:`` (or ``/**``) mapping of a ROS params file."""
    data = yaml.safe_load(Path(path).read_text()) or {}
    for key in (node_name, "/" + node_name, "/**"):
        section = data.get(key)
        if isinstance(section, dict) and isinstance(section.get("ros__parameters"), dict):
            return dict(section["ros__parameters"])
    raise ParameterError(f"{path}: no '{node_name}: ros__parameters:' section")


def defaults(node_name: str, specs: dict[str, Spec], builtin: dict[str, Any], filename: str) -> dict[str, Any]:
    """Defaults of a node's parameters: built-in values overlaid by the packaged params file."""
    values = dict(builtin)
    path = find_config(filename)
    if path is not None:
        for name, value in read_params_file(path, node_name).items():
            if name in specs:
                values[name] = specs[name].check(name, value)
    return values


def declare(node, specs: dict[str, Spec], values: dict[str, Any], read_only=()) -> dict[str, Any]:
    """Declare every parameter of ``specs`` on ``node``; returns the resulting values.

    Overrides from ``-p name:=value`` or ``--params-file`` that have the wrong type or lie out of range
    raise :class:`ParameterError` with one clear line (rclpy's own exceptions are long and nested).
    """
    from rclpy.exceptions import InvalidParameterTypeException, ParameterException

    out = {}
    for name, spec in specs.items():
        try:
            param = node.declare_parameter(name, values[name], spec.descriptor(name, name in read_only))
        except InvalidParameterTypeException as exc:
            got = _override_repr(exc)
            raise ParameterError(f"parameter {name}{got} has the wrong type: expected {spec.expected()}") from None
        except ParameterException as exc:
            override = getattr(node, "_parameter_overrides", {}).get(name)
            got = f"={override.value!r}" if override is not None else ""
            why = "is out of range" if "out of range" in str(exc) else f"was rejected ({exc})"
            raise ParameterError(f"parameter {name}{got} {why}: expected {spec.expected(hint=False)}") from None
        value = param.value
        out[name] = spec.check(name, value)
    return out


def _override_repr(exc: Exception) -> str:
    text = str(exc)
    marker = "to '"
    if marker in text:
        return "=" + text.split(marker, 1)[1].split("'", 1)[0]
    return ""


def env_config(values: dict[str, Any]) -> EnvConfig:
    """EnvConfig from parameter values (validated again by EnvConfig itself)."""
    return EnvConfig(**{name: values[name] for name in ENV_SPECS})
