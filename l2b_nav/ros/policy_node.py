"""policy: runs a trained (L2B-)SARL planner on observed pedestrians; publishes /cmd_vel and /beep.

Subscribes /humans (PointCloud2, or PoseArray with ``humans_type``), /odom (Odometry), /goal (PoseStamped,
transient local) and /goal_pose (PoseStamped, volatile: RViz's "2D Goal Pose"); publishes /cmd_vel (Twist, or
TwistStamped with ``cmd_vel_stamped``), /beep (Bool) and /goal_status (String, transient local: active, reached,
aborted). The parameters state the robot (``kinematics``, ``robot_radius``, ``v_pref`` and its limits,
:mod:`~l2b_nav.ros.motion`); a model that does not cover it (``learn.profile``) is refused with one line. Within
``goal_tolerance`` of the goal the robot stops. Two triggers (parameter ``trigger``):

- ``stamp`` (crowd_sim): one reply (/cmd_vel + /beep) for every stamp that /humans and /odom share,
  decided on that pair: exactly the offline evaluator's decisions in lockstep.
- ``rate`` (a robot): a timer at ``control_rate`` decides from the latest /humans and the latest
  /odom, each checked for age, pedestrians predicted forward to the decision time.
- ``auto`` (default): ``stamp`` while the node runs on simulated time (``use_sim_time``), else ``rate``.

When ``use_sim_time`` was not set by the user, the node follows /clock while a publisher of it exists
(one log line each way), so ``ros2 run l2b_nav policy`` works as typed next to crowd_sim and stays on
wall time on a robot. /cmd_vel is the body-frame velocity (REP 103) by default. Without a goal, with
stale, malformed or inconsistent (frames) inputs, or when the decision fails, the reply is a stop
and no beep, with a throttled log saying why; silence stops the robot within ``observation_timeout``
of wall time whatever the ROS clock does. ``policy``, ``beta`` and ``model_path`` switch the model
live (a failed load keeps the old one and answers the set with the reason). With ``site_memory`` the node
remembers over its goals whether the site's crowd obeys beeps (``l2b_nav.learn.site``; a model switch keeps
that memory) and logs each change of the site's verdict.

Detections in the body frame (``base_frame`` or odometry's ``child_frame_id``) or in ``sensor_frame`` are placed with
the odometry at their stamp and the static sensor offset (:mod:`~l2b_nav.ros.placement`). With the rate trigger a
detector's bad message (NaN, malformed, a frame the node cannot place) is said once and ignored: the robot stops
only by the rule of :func:`~l2b_nav.ros.observations.humans_rule` (silence longer than ``humans_timeout``).

This class only wires ROS: parameters, subscriptions, publishers, timers, logs. What it decides with lives in
ROS-free modules beside it: :mod:`~l2b_nav.ros.clock_follow` (clock, trigger, stamp order),
:mod:`~l2b_nav.ros.observations` (inputs and their checks), :mod:`~l2b_nav.ros.model_switch` (loading and live
switching), :mod:`~l2b_nav.ros.site_keeper` (``site_memory``), :mod:`~l2b_nav.ros.latency` (the counts and
latencies ``bench ros`` reads) and :mod:`~l2b_nav.learn.robot_loop` (the rate trigger's tick, which ``eval --loop
robot`` runs offline).
"""
from __future__ import annotations

import math
import sys
import time

import numpy as np
from geometry_msgs.msg import PoseArray, Twist, TwistStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Bool, Header, String

from l2b_nav.learn.robot_loop import RateLoop
from l2b_nav.ros import conversions as conv
from l2b_nav.ros import model_switch as models
from l2b_nav.ros import motion, placement
from l2b_nav.ros import observations as obs
from l2b_nav.ros.clock_follow import CLOCK_CHECK_S, ClockFollower, resolve_trigger, stamp_order
from l2b_nav.ros.crowd_sim_node import CMD_QOS, LATCHED_QOS, OBS_QOS
from l2b_nav.ros.latency import DecisionStats
from l2b_nav.ros.observations import GOAL_WAIT_S, Goal, Humans, Odom
from l2b_nav.ros.params import BUILTIN_POLICY_DEFAULTS, POLICY_SPECS, ParameterError, declare, defaults
from l2b_nav.ros.site_keeper import SiteKeeper
from l2b_nav.ros.spin import run_node
from l2b_nav.sense.tracking import VelocityEstimator

NODE_NAME = "policy"
READ_ONLY = ("num_threads", "trigger", "control_rate", "site_memory", "site_memory_file", "cmd_vel_stamped",
             "humans_type",
             *motion.PROFILE_PARAMS)
GOAL_POSE_QOS = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.VOLATILE)  # RViz's "2D Goal Pose" publisher
ACTIVE, REACHED, ABORTED = "active", "reached", "aborted"  # goal_status
WATCHDOG_PERIOD_S = 0.05  # steady clock: how often silence is checked
GOAL_WAIT_PERIOD_S = 0.05  # steady clock: how often an observation waiting for the first goal is looked at


class PolicyNode(Node):
    """Decision maker: /humans + /odom + /goal -> /cmd_vel + /beep."""

    def __init__(self, planner=None, **node_kwargs):
        super().__init__(NODE_NAME, **node_kwargs)
        values = defaults(NODE_NAME, POLICY_SPECS, BUILTIN_POLICY_DEFAULTS, "policy.yaml")
        self.p = declare(self, POLICY_SPECS, values, read_only=READ_ONLY)  # descriptors with ranges or choices
        self.profile = motion.RobotProfile.from_params(self.p)  # the robot this node drives
        try:
            self.profile.check()
        except ValueError as exc:
            raise ParameterError(str(exc)) from None
        # Publishers before the model: they exist even if loading it takes a while (or fails). QoS: reliable,
        # volatile, depth 10, the usual cmd_vel profile (teleop tools and crowd_sim match it); goal_status latched.
        self.cmd_type = TwistStamped if self.p["cmd_vel_stamped"] else Twist  # one type per topic, set at start
        self.pub_cmd = self.create_publisher(self.cmd_type, "cmd_vel", CMD_QOS)
        self.pub_beep = self.create_publisher(Bool, "beep", CMD_QOS)
        self.pub_status = self.create_publisher(String, "goal_status", LATCHED_QOS)
        # the rate trigger's robot loop (learn.robot_loop, shared with eval --loop robot): the limiter's last command
        # and the last cloud observed; period and r_b set below and at each model install
        self.loop = RateLoop(self.profile, 0.25, 0.0)
        self.loop.delay_ns = round(self.p["actuation_delay"] * 1e9)
        self._goal_frames_warned: set[str] = set()
        overrides = getattr(self, "_parameter_overrides", {})  # -p / --params-file / parameter_overrides
        self.clock_follower = ClockFollower(explicit="use_sim_time" in overrides)
        self._auto_clock = False  # True while this node itself changes use_sim_time
        if self.p["site_memory"] and self.profile.kinematics != "holonomic":
            raise ParameterError(f"parameter site_memory=True is invalid with kinematics={self.profile.kinematics!r}: "
                                 "the site's beep-trusting model drives a holonomic robot; set site_memory:=false")
        self.site = SiteKeeper(self.p["site_memory_file"], self.get_logger(), self.p["num_threads"]) \
            if self.p["site_memory"] else None
        self.models = models.ModelSwitch(self.site, check=self._check_covers)
        self.stats = DecisionStats()
        self.planner = None
        if planner is not None:
            self._check_covers(planner)
        self._install(planner if planner is not None else self.models.load(self.p))
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._post_set_parameters)

        self.humans: Humans | None = None
        self.odom: Odom | None = None
        self.goal: Goal | None = None
        self.estimator = VelocityEstimator(self.p["max_human_speed"], self.p["observation_timeout"],
                                           self.p["detection_noise"])
        self._radius_of: dict[int, float] = {}  # track id -> radius last detected (coasted tracks keep it)
        self.odom_history = placement.OdomHistory(self.p["observation_timeout"] + 1.0)  # places body/sensor clouds
        self.odom_child = ""  # odometry's child_frame_id: a body frame too
        self._said: set[str] = set()  # reasons already logged once
        self._nobody_said = False  # rate trigger: "nobody in view" logged for this silence
        self.answered_ns = -1  # stamp trigger: latest observation stamp answered
        self.answered_at: tuple[int, float] | None = None  # (ROS ns, steady s) of the latest reply
        self.waiting_since: float | None = None  # wall time an observation started waiting for a goal
        self._said_estimating = False
        self._waiting_stop_sent = False  # rate trigger: the stop for missing inputs went out
        self.steady = Clock(clock_type=ClockType.STEADY_TIME)
        # The goal subscription first: when a new goal and an observation are ready at once, the executor
        # serves entities in creation order, so the observation is decided with the new goal. QoS: the goal
        # latched (transient local, depth 1), observations reliable and volatile with a small queue.
        self.sub_goal = self.create_subscription(conv.PoseStamped, "goal", self._on_goal, LATCHED_QOS)
        self.sub_goal_pose = self.create_subscription(conv.PoseStamped, "goal_pose", self._on_goal_pose,
                                                      GOAL_POSE_QOS)  # RViz's "2D Goal Pose": volatile
        humans_type = PoseArray if self.p["humans_type"] == "PoseArray" else conv.PointCloud2  # one type per topic
        self.sub_humans = self.create_subscription(humans_type, "humans", self._on_humans, OBS_QOS)
        self.sub_odom = self.create_subscription(conv.Odometry, "odom", self._on_odom, OBS_QOS)
        rate = self.p["control_rate"] or 1.0 / self.planner.env_cfg.time_step
        self.control_rate = rate
        self.loop.period = 1.0 / rate
        self.control_timer = self.prewarm_timer = None
        if self.p["trigger"] != "stamp":  # on the node's clock: ROS time (simulated time under use_sim_time)
            self.control_timer = self.create_timer(1.0 / rate, self._on_control_tick)
            # one-shot, re-armed after every tick to fire `prewarm` seconds before the next one
            self.prewarm_timer = self.create_timer(1.0 / rate, self._on_prewarm, autostart=False)
        # Safety and reports on the steady clock: they run whatever the ROS clock does.
        self.watchdog = self.create_timer(WATCHDOG_PERIOD_S, self._on_watchdog, clock=self.steady)
        self.report_timer = self.create_timer(self.p["latency_report_period"], self.report_latency, clock=self.steady)
        self.goal_wait_timer = self.create_timer(GOAL_WAIT_PERIOD_S, self._on_goal_wait, clock=self.steady)
        self.clock_timer = None
        if not self.clock_follower.explicit:
            self.clock_timer = self.create_timer(CLOCK_CHECK_S, self._follow_clock, clock=self.steady)
        self.get_logger().info(
            f"{self._model_line()} trigger={self.p['trigger']} control_rate={rate:g} Hz "
            f"cmd_vel={self.cmd_type.__name__} cmd_vel_frame={self.p['cmd_vel_frame']} humans={humans_type.__name__} "
            f"{self._profile_line()} "
            f"threads={self.p['num_threads']} "
            f"clock: {self.clock_follower.describe(self._sim_time())}")

    # -- what bench ros and the tests read ------------------------------------------------------------
    decisions = property(lambda self: self.stats.decisions)
    stops = property(lambda self: self.stats.stops)
    beeps = property(lambda self: self.stats.beeps)
    prewarms = property(lambda self: self.stats.prewarms)
    prewarm_failures = property(lambda self: self.stats.prewarm_failures)
    latencies = property(lambda self: self.stats.latencies)

    def latency_stats(self) -> dict:
        return self.stats.stats()

    def latency_line(self) -> str | None:
        return self.stats.line()

    def report_latency(self) -> None:
        line = self.latency_line()
        if line:
            self.get_logger().info(line)

    # -- model ----------------------------------------------------------------------------------------
    def _install(self, planner) -> None:
        """Decide with ``planner`` from now on (between two decisions: callbacks never run during one)."""
        self.planner = planner
        cfg = planner.env_cfg
        self.robot_radius, self.v_pref, self.r_b = self.profile.robot_radius, self.profile.v_pref, cfg.beep_range
        self.loop.beep_range = cfg.beep_range
        models.apply_guards(planner, self.p)
        failed = models.warm_up(planner)
        if failed:
            self.get_logger().warning(failed)
        self._reset_planner()

    def _reset_planner(self) -> None:
        """A new episode (new goal, restarted stream, new model): the planner forgets who responded to beeps."""
        self.planner.reset()
        if self.site is not None:
            self.site.goal_done()

    def _check_covers(self, planner) -> None:
        """ParameterError (one line) unless the planner's model covers the stated robot (``learn.profile.check``;
        a model that records no profile covers the paper's robot only)."""
        from l2b_nav.learn.profile import check

        meta = getattr(planner, "meta", {}) or {}
        try:
            check(meta, name=f"the model ({self.p['model_path'] or 'bundled'})",
                  **{k: getattr(self.profile, k) for k in motion.PROFILE_PARAMS})
        except ValueError as exc:
            raise ParameterError(f"{exc}; the robot does not move") from None

    def _profile_line(self) -> str:
        pr = self.profile
        limits = " ".join(f"{k}={getattr(pr, k):g}" for k in ("omega_max", "accel_max", "angular_accel_max")
                          if getattr(pr, k) > 0)
        return (f"robot: {pr.kinematics} r={pr.robot_radius:g} m v_pref={pr.v_pref:g} m/s"
                + (f" {limits}" if limits else "") + f" goal_tolerance={self._tolerance():g} m")

    def _tolerance(self) -> float:
        return self.p["goal_tolerance"] or self.profile.robot_radius

    def _model_line(self) -> str:
        line = models.describe(self.planner, self.p)
        return line + (" " + self.site.describe() if self.site is not None else "")

    def destroy_node(self) -> None:
        if getattr(self, "site", None) is not None:
            self.site.close(self.planner)
        super().destroy_node()

    # -- parameters -----------------------------------------------------------------------------------
    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        changes = {}
        for prm in params:
            if prm.name in READ_ONLY:
                return SetParametersResult(successful=False, reason=f"{prm.name} cannot change at run time; "
                                                                    "restart the node with the new value")
            if prm.name in POLICY_SPECS:
                try:
                    changes[prm.name] = POLICY_SPECS[prm.name].check(prm.name, prm.value)
                except ParameterError as exc:
                    return SetParametersResult(successful=False, reason=str(exc))
        why = self.models.validate(self.p, changes)  # a model change: loaded now, installed once accepted
        if why is not None:
            self.get_logger().error(why)
            return SetParametersResult(successful=False, reason=why)
        return SetParametersResult(successful=True)

    def _post_set_parameters(self, params: list[Parameter]) -> None:
        names = {prm.name for prm in params}
        for prm in params:
            if prm.name in self.p:
                self.p[prm.name] = prm.value
        if "use_sim_time" in names and not self._auto_clock:
            self.clock_follower.explicit = True  # the user chose: stop following /clock on our own
        if names & set(models.GUARDS):
            models.apply_guards(self.planner, self.p)
        if "actuation_delay" in names:
            self.loop.delay_ns = round(self.p["actuation_delay"] * 1e9)
        if "detection_noise" in names:  # another filter from the next cloud on; tracks and ids are kept
            self.estimator.set_noise(self.p["detection_noise"])
        if names & {"max_human_speed", "observation_timeout"}:
            self.estimator.max_speed = self.p["max_human_speed"]
            self.estimator.forget_s = self.p["observation_timeout"]
            self.odom_history.span_ns = int((self.p["observation_timeout"] + 1.0) * 1e9)
        planner = self.models.take(self.p)
        if planner is not None:
            self._install(planner)
            self.get_logger().info(f"model switched: {self._model_line()}")

    # -- clock ----------------------------------------------------------------------------------------
    def _sim_time(self) -> bool:
        return bool(self.get_parameter("use_sim_time").value)

    def _trigger(self) -> str:
        return resolve_trigger(self.p["trigger"], self._sim_time())

    def _follow_clock(self, now_check: bool = False) -> None:
        """use_sim_time not set by the user: follow /clock while a publisher of it exists."""
        if self.clock_follower.explicit:
            return
        on = self.clock_follower.check(self.count_publishers("/clock") > 0, self._sim_time(), now_check)
        if on is None:
            return
        self._auto_clock = True
        try:
            self.set_parameters([Parameter("use_sim_time", value=on)])
        finally:
            self._auto_clock = False
        self.get_logger().info(self.clock_follower.message(on, self._trigger()))

    def _maybe_follow_clock(self) -> None:
        if self.clock_follower.wants_check(self._sim_time()):
            self._follow_clock(now_check=True)  # before deciding on this input with the wrong clock

    # -- inputs ---------------------------------------------------------------------------------------
    def _on_goal(self, msg) -> None:
        """/goal (latched, crowd_sim's): the goal starts at its stamp (on arrival if unstamped, rate trigger)."""
        self._take_goal(msg, "goal")

    def _on_goal_pose(self, msg) -> None:
        """/goal_pose (volatile, RViz's "2D Goal Pose"): the goal starts on arrival, whatever its stamp says."""
        self._take_goal(msg, "goal_pose")

    def _take_goal(self, msg, topic: str) -> None:
        try:
            xy = conv.pose_to_goal(msg)
        except conv.ObservationError as exc:
            self.get_logger().error(f"{exc}: goal ignored", throttle_duration_sec=2.0)
            return
        stamp, frame = conv.to_ns(msg.header.stamp), msg.header.frame_id
        if topic == "goal_pose":
            stamp = start = self.get_clock().now().nanoseconds
        else:
            if self.goal is not None and self.goal.same(stamp, frame, xy):
                return  # the same goal again (latched re-delivery)
            start = stamp
            if stamp == 0 and self._trigger() == "rate":  # an unstamped goal (ros2 topic pub): starts on arrival
                start = self.get_clock().now().nanoseconds
        self.goal = Goal(stamp, start, xy, frame, topic)
        self._reset_planner()
        if self.odom is not None and self._goal_frame_differs(self.goal, self.odom):
            return
        self._set_goal_state(ACTIVE)
        if topic == "goal_pose":  # a person's goal (RViz): say so; crowd_sim's per-episode goals stay quiet
            self.get_logger().info(f"goal ({xy[0]:.2f}, {xy[1]:.2f}) in {frame!r} from /goal_pose: active")
        if self._trigger() == "stamp":
            self._decide_stamp()

    def _set_goal_state(self, state: str) -> None:
        """The current goal becomes ``state``; goal_status (latched) says so."""
        self.goal.state = state
        self.pub_status.publish(String(data=state))

    def _goal_frame_differs(self, g: Goal, o: Odom) -> bool:
        """A goal in another frame than odometry's (the node has no TF): aborted, one warning per frame."""
        if g.frame == o.frame:
            return False
        if g.state != ABORTED:
            if g.frame not in self._goal_frames_warned:
                self._goal_frames_warned.add(g.frame)
                self.get_logger().warning(
                    f"frames differ: /{g.topic} is in {g.frame!r} but /odom in {o.frame!r} (the policy has no TF: "
                    f"publish goals in {o.frame!r}; in RViz set the fixed frame to {o.frame!r}): goal aborted, "
                    "robot stopped")
            self._set_goal_state(ABORTED)
        return True

    def _goal_done(self, g: Goal, o: Odom) -> bool:
        """True when the robot must stand for this goal: reached (logged once) or aborted."""
        if self._goal_frame_differs(g, o):
            return True
        # only odometry from the goal's start on can tell it reached (a simulator's robot teleports at a new episode)
        if g.state == ACTIVE and o.stamp >= g.start and motion.goal_reached(o.pos, g.xy, self._tolerance()):
            self.get_logger().info(f"goal ({g.xy[0]:.2f}, {g.xy[1]:.2f}) reached: {math.hypot(*(o.pos - g.xy)):.2f} "
                                   f"m < goal_tolerance {self._tolerance():g} m, robot stopped")
            self._set_goal_state(REACHED)
        elif g.state == REACHED and not motion.goal_reached(o.pos, g.xy, self._tolerance()):
            # out of the tolerance again (pushed, or odometry that ran ahead of the robot): drive on to the goal
            if not g.left:
                g.left = True
                self.get_logger().info(f"goal ({g.xy[0]:.2f}, {g.xy[1]:.2f}): the robot is "
                                       f"{math.hypot(*(o.pos - g.xy)):.2f} m away again, beyond goal_tolerance "
                                       f"{self._tolerance():g} m: driving on")
            self._set_goal_state(ACTIVE)
        return g.state != ACTIVE

    def _on_goal_wait(self) -> None:
        if self.waiting_since is not None and time.monotonic() - self.waiting_since >= GOAL_WAIT_S:
            self._decide_stamp()

    def _on_humans(self, msg) -> None:
        stamp = conv.to_ns(msg.header.stamp)
        if self._old(stamp, self.humans):
            return
        frame = msg.header.frame_id
        try:
            det = conv.poses_to_detections(msg) if isinstance(msg, PoseArray) else conv.cloud_to_detections(msg)
        except conv.ObservationError as exc:
            self._drop_humans(stamp, str(exc))
            return
        kind = placement.frame_kind(frame, None if self.odom is None else self.odom.frame, self._body_frames(),
                                    self.p["sensor_frame"])
        if kind is None and self._trigger() == "rate":
            self._say_once(f"frame {frame}", f"frames differ: /humans is in {frame!r} but /odom in "
                           f"{self.odom.frame!r}, and {frame!r} is neither base_frame {self.p['base_frame']!r}, "
                           f"odometry's child_frame_id {self.odom_child!r} nor sensor_frame "
                           f"{self.p['sensor_frame']!r} (the policy has no TF; set -p sensor_frame:={frame} and the "
                           "sensor_x, sensor_y, sensor_yaw offset, or publish in odometry's frame): clouds in "
                           f"{frame!r} ignored; the robot stops after humans_timeout={self._humans_timeout():g} s "
                           "without a usable one")
            return
        if kind in (placement.BODY, placement.SENSOR):  # kind None (stamp trigger): the decision stops the robot
            offset = (self.p["sensor_x"], self.p["sensor_y"], self.p["sensor_yaw"]) if kind == placement.SENSOR \
                else (0.0, 0.0, 0.0)
            try:
                pos, yaw = self.odom_history.pose_at(stamp, self.p["observation_timeout"])
            except placement.PlacementError as exc:
                self._drop_humans(stamp, f"/humans in {frame!r} cannot be placed: {exc}", key=f"place {frame}")
                return
            det.xy = placement.place(det.xy, pos, yaw, offset)
            if det.vel is not None:  # relative to a moving frame: estimated again from the placed positions
                self._say_once(f"vel {frame}", f"/humans in {frame!r}: vx, vy in a moving frame are ignored, "
                               "velocities estimated from the positions placed in odometry's frame")
                det.vel = None
            frame = self.odom.frame if self.odom is not None else frame
        ids, coast = det.ids, None
        if det.vel is None:
            if not self._said_estimating:
                self._said_estimating = True
                how = "by id" if ids is not None else "by nearest neighbour (no id field)"
                self.get_logger().info(f"/humans has no vx, vy: velocities estimated from consecutive clouds {how}"
                                       + ("" if det.radius is not None else
                                          f", radius {self.p['default_human_radius']} m (no radius field)"))
            det.xy, det.vel, ids = self.estimator.update(stamp * 1e-9, det.xy, ids)  # smoothed when noisy
            coast = self.estimator.coasted(stamp * 1e-9, ids)  # id tracks missed in this cloud (sense.tracking)
        elif ids is None:  # velocities but no ids: nearest-neighbour tracks still tell pedestrians apart
            ids = self.estimator.update(stamp * 1e-9, det.xy)[2]
        states = det.humans(self.p["default_human_radius"])
        if coast is not None:  # a tracker reports a pedestrian missed for a frame where it goes, at its last radius
            self._radius_of.update(zip(ids.tolist(), states[:, 4].tolist()))
            r = [self._radius_of.get(i, self.p["default_human_radius"]) for i in coast[2].tolist()]
            states = np.concatenate([states, np.column_stack([coast[0], coast[1], r])])
            ids = np.concatenate([ids, coast[2]])
        states[:, 4] += self.estimator.margin  # detection_noise: the planner keeps clear of where they may be
        if len(self._radius_of) > 64 + 4 * len(self.estimator.tracks):  # forget tracks the estimator forgot
            self._radius_of = {i: r for i, r in self._radius_of.items() if i in self.estimator.tracks}
        self.humans = Humans(stamp, time.monotonic(), states, ids, frame)
        self._nobody_said = False
        self._maybe_follow_clock()
        if self._trigger() == "stamp":
            self._decide_stamp()

    def _humans_timeout(self) -> float:
        """The longest silence on /humans before the robot stops (humans_timeout; 0 = observation_timeout)."""
        return self.p["humans_timeout"] or self.p["observation_timeout"]

    def _body_frames(self) -> tuple[str, ...]:
        """Frames of the robot's body: base_frame and odometry's child_frame_id."""
        return tuple(f for f in (self.p["base_frame"], self.odom_child) if f)

    def _say_once(self, key: str, line: str) -> None:
        if key not in self._said:
            self._said.add(key)
            self.get_logger().warning(line)

    def _drop_humans(self, stamp: int, why: str, key: str | None = None) -> None:
        """A /humans message the node cannot use. Stamp trigger: a stop for its stamp. Rate trigger: said once and
        ignored; only the silence rule (humans_timeout) stops the robot."""
        if self._trigger() == "stamp":
            self._bad_input(stamp, f"{why}: observation dropped, robot stopped")
            return
        self._say_once(key or "".join(c for c in why if not c.isdigit()),  # one line per kind, whatever the counts
                       f"{why}: message ignored (said once); the robot stops after humans_timeout="
                       f"{self._humans_timeout():g} s without a usable one")

    def _on_odom(self, msg) -> None:
        stamp = conv.to_ns(msg.header.stamp)
        if self._old(stamp, self.odom):
            return
        try:
            pos, vel, yaw = conv.odom_to_robot(msg)
            omega = float(msg.twist.twist.angular.z)
            if not math.isfinite(omega):
                raise conv.ObservationError("/odom: NaN or infinite angular.z")
        except conv.ObservationError as exc:
            self._bad_input(stamp, f"{exc}: observation dropped, robot stopped")
            return
        self.odom = Odom(stamp, time.monotonic(), pos, vel, yaw, msg.header.frame_id, omega)
        self.odom_history.add(stamp, pos, yaw, vel, omega)
        self.odom_child = msg.child_frame_id
        self._maybe_follow_clock()
        if self._trigger() == "stamp":
            self._decide_stamp()

    def _bad_input(self, stamp: int, line: str) -> None:
        self.get_logger().error(line, throttle_duration_sec=2.0)
        if self._trigger() == "stamp":
            self._reply_stop(stamp)
        else:
            self.humans = self.odom = None  # no decision on older data until good inputs arrive again
            self._stop()

    def _old(self, stamp: int, latest) -> bool:
        """True for an input to ignore: already answered (stamp trigger) or not newer than the latest one of its
        topic (rate trigger). Stamps far behind mean a restarted source: start over."""
        trigger, latest_ns = self._trigger(), None if latest is None else latest.stamp
        order = stamp_order(stamp, trigger, self.answered_ns, latest_ns, self.p["observation_timeout"])
        if order == "restart":
            self._start_over(stamp, self.answered_ns if trigger == "stamp" else latest_ns)
        return order == "old"

    def _start_over(self, stamp: int, ref: int) -> None:
        """Stamps far behind the last ones (``ref``): the source restarted (e.g. a new crowd_sim)."""
        self.get_logger().info(f"observation stamps jumped back by {(ref - stamp) * 1e-9:.2f} s "
                               "(source restarted?): starting over")
        self.answered_ns, self.humans, self.odom = -1, None, None
        self.estimator.reset()
        self._radius_of.clear()
        self.odom_history.clear()
        self._reset_planner()
        if self.goal is not None and self.goal.stamp > stamp:
            if self.goal.state == ACTIVE:
                self._set_goal_state(ABORTED)
            self.goal = None  # from before the restart; the new source publishes its own (latched)

    def _decide(self, robot: np.ndarray, humans: np.ndarray, t: float, ids, observe: bool = True):
        """``observe``: the cloud is new since the last decision (only then does the planner score the
        pedestrians' response to its last beep; a rate trigger may decide twice on one cloud)."""
        if self.profile.kinematics == "unicycle":  # its turn rate now: the planner's angular acceleration limit
            return self.planner.decide(robot, humans, t, ids=ids, observe=observe, omega=self._omega)
        return self.planner.decide(robot, humans, t, ids=ids, observe=observe)

    @property
    def _omega(self) -> float:
        """The robot's turn rate now (odometry's angular.z), 0 before any odometry."""
        return self.odom.omega if self.odom is not None else 0.0

    def _robot(self, o: Odom, g: Goal) -> np.ndarray:
        heading = o.yaw if self.profile.kinematics == "unicycle" else 0.0  # a holonomic robot's heading is 0
        return obs.robot_state(o, g, self.robot_radius, self.v_pref, self.r_b, heading)

    def _stale(self, items, future: bool = False) -> str | None:
        return obs.stale(items, self.get_clock().now().nanoseconds, time.monotonic(), self.p["observation_timeout"],
                         self._sim_time(), future)

    # -- stamp trigger --------------------------------------------------------------------------------
    def _decide_stamp(self) -> None:
        h, o = self.humans, self.odom
        if h is None or o is None or h.stamp != o.stamp or h.stamp <= self.answered_ns:
            return
        t0 = time.perf_counter()
        stamp = h.stamp
        log = self.get_logger()
        if self.goal is None:
            # The goal (latched) may still be on its way at start-up: wait up to GOAL_WAIT_S, then stop.
            if self.waiting_since is None:
                self.waiting_since = time.monotonic()
            if time.monotonic() - self.waiting_since < GOAL_WAIT_S:
                return
            log.warning("no goal received on goal yet: robot stopped", throttle_duration_sec=5.0)
            self._reply_stop(stamp)
            return
        g = self.goal
        if self._goal_frame_differs(g, o):
            self._reply_stop(stamp)
            return
        why = obs.frames_differ(h, o, g)
        if why is None and g.stamp > stamp:
            why = "observation is older than the current goal: robot stopped"
        if why is None:
            why = self._stale([("the observation", stamp, min(h.arrival, o.arrival))])
        if why is not None:
            log.warning(why, throttle_duration_sec=5.0)
            self._reply_stop(stamp)
            return
        if self._goal_done(g, o):
            self._reply_stop(stamp)
            return
        try:
            d = self._decide(self._robot(o, g), h.states, (stamp - g.start) * 1e-9, h.ids)
            command, beep = self._command(d), bool(d.beep)
        except Exception as exc:  # noqa: BLE001 - any failure must stop the robot, not the node
            log.error(f"decision failed ({exc.__class__.__name__}: {exc}): robot stopped", throttle_duration_sec=5.0)
            self._reply_stop(stamp)
            return
        self._publish(command, beep, o, stamp)
        self.answered_ns = max(self.answered_ns, stamp)
        self.waiting_since = None
        self.stats.decided(time.perf_counter() - t0, beep)

    def _reply_stop(self, stamp: int) -> None:
        self._stop()
        self.answered_ns = max(self.answered_ns, stamp)
        self.waiting_since = None

    # -- rate trigger ---------------------------------------------------------------------------------
    def _on_control_tick(self) -> None:
        if self._trigger() != "rate":
            self.stats.forget_tick()  # lateness is measured again from the next rate tick on
            return
        t0 = time.perf_counter()
        late = self.stats.tick_late(self.get_clock().now().nanoseconds, self._sim_time())
        before = self.stats.decisions
        try:
            self._control_tick(t0)
        finally:
            until = self.control_timer.time_until_next_call()
            self._arm_prewarm(until)
            self.stats.schedule_tick(self.get_clock().now().nanoseconds, until, self._sim_time())
        self.stats.tick_done(late, before)

    def _arm_prewarm(self, until: int | None) -> None:
        """Fire :meth:`_on_prewarm` ``prewarm`` seconds before the next control tick, due in ``until`` ns
        (0: not at all)."""
        lead_ns = int(self.p["prewarm"] * 1e9)
        if lead_ns <= 0 or until is None or until <= lead_ns:
            return
        self.prewarm_timer.timer_period_ns = until - lead_ns
        self.prewarm_timer.reset()

    def _on_prewarm(self) -> None:
        """Score the latest inputs once and throw the result away: the next tick's decision then finds the
        planner's code and data in the CPU caches (after 0.25 s idle its first numeric operations cost 2-3x).
        Nothing is published and the planner's state is untouched (``observe=False, record=False``)."""
        self.prewarm_timer.cancel()  # one shot per tick
        h, o, g = self.humans, self.odom, self.goal
        if self._trigger() != "rate" or h is None or o is None or g is None:
            return
        try:
            inp = self.loop.peek(h, o, g, self.get_clock().now().nanoseconds + int(self.p["prewarm"] * 1e9))
            kw = {"omega": inp.omega} if self.profile.kinematics == "unicycle" else {}
            self.planner.decide(inp.robot, inp.humans, inp.t, ids=inp.ids, observe=False, record=False, **kw)
            self.stats.prewarmed(True)
        except Exception:  # noqa: BLE001 - the tick itself decides (and reports) on these inputs
            self.stats.prewarmed(False)

    def _control_tick(self, t0: float) -> None:
        log = self.get_logger()
        h, o, g = self.humans, self.odom, self.goal
        missing = [name for name, x in (("/humans", h), ("/odom", o), ("/goal", g)) if x is None]
        if missing:
            if not self._waiting_stop_sent:  # one stop per wait (no input at all: nothing to decide on)
                log.warning(f"waiting for {' and '.join(missing)}: robot stopped", throttle_duration_sec=5.0)
                self._stop()
                self._waiting_stop_sent = True
            return
        self._waiting_stop_sent = False
        now_ros = self.get_clock().now().nanoseconds
        if self._goal_frame_differs(g, o):
            self._stop()
            return
        why = obs.frames_differ(h, o, g) or self._stale([("/odom", o.stamp, o.arrival)], future=True)
        nobody = False
        if why is None:
            why, nobody = obs.humans_rule(h, now_ros, time.monotonic(), self.p["observation_timeout"],
                                          self._humans_timeout(), self._sim_time())
        if why is not None:
            log.warning(why, throttle_duration_sec=5.0)
            self._stop()
            return
        if self._goal_done(g, o):
            self._stop()
            return
        try:
            inp = self.loop.inputs(h, o, g, now_ros)  # pedestrians predicted to now (learn.robot_loop)
            humans, ids = inp.humans, inp.ids
            if nobody:  # the detector is alive but silent: nobody in view
                if not self._nobody_said:
                    self._nobody_said = True
                    log.info(f"no /humans for more than observation_timeout={self.p['observation_timeout']} s "
                             f"(within humans_timeout={self._humans_timeout():g} s): nobody in view")
                humans, ids = humans[:0], None if ids is None else ids[:0]
            d = self._decide(inp.robot, humans, inp.t, ids, inp.observe)
            command, beep = self._command(d), bool(d.beep)
        except Exception as exc:  # noqa: BLE001 - any failure must stop the robot, not the node
            log.error(f"decision failed ({exc.__class__.__name__}: {exc}): robot stopped", throttle_duration_sec=5.0)
            self._stop()
            return
        self._publish(command, beep, o, now_ros)
        self.stats.decided(time.perf_counter() - t0, beep)

    # -- outputs --------------------------------------------------------------------------------------
    def _command(self, d) -> tuple[float, float]:
        """The decision's command within the robot's limits (:mod:`~l2b_nav.ros.motion`): world (vx, vy) for a
        holonomic robot, (v, omega) for a unicycle; the limits bound its change per control period."""
        return self.loop.command(d)

    def _publish(self, command: tuple[float, float], beep: bool, o: Odom | None = None,
                 stamp_ns: int | None = None) -> None:
        """/cmd_vel and /beep. Holonomic: ``command`` = world (vx, vy), sent in the body frame (REP 103, rotated by
        the odometry yaw) or in /odom's frame (cmd_vel_frame world). Unicycle: (v, omega) as linear.x, angular.z,
        linear.y 0. A TwistStamped is stamped ``stamp_ns``, the time the command was decided for (default now)."""
        now = self.get_clock().now().nanoseconds
        self.loop.sent(command, now if stamp_ns is None else stamp_ns)
        twist = Twist()
        frame = self.p["base_frame"]
        if self.profile.kinematics == "unicycle":
            twist.linear.x, twist.angular.z = command
        else:
            vx, vy = command
            if self.p["cmd_vel_frame"] == "body":
                vx, vy = conv.rotate(vx, vy, -(o.yaw if o is not None else 0.0))  # REP 103: the robot's own frame
            elif o is not None:
                frame = o.frame
            twist.linear.x, twist.linear.y = vx, vy
        if self.cmd_type is TwistStamped:
            msg = TwistStamped(header=Header(stamp=conv.to_time(now if stamp_ns is None else stamp_ns),
                                             frame_id=frame), twist=twist)
        else:
            msg = twist
        self.pub_cmd.publish(msg)
        self.pub_beep.publish(Bool(data=beep))
        self.answered_at = (self.get_clock().now().nanoseconds, time.monotonic())

    def _stop(self) -> None:
        """A zero command at once (a stop is never rate-limited: the base's own limits brake it)."""
        self.stats.stopped()
        self._publish((0.0, 0.0), False, self.odom)
        self.answered_at = None  # the robot stands: nothing left for the watchdog to stop

    def _on_watchdog(self) -> None:
        """No reply for observation_timeout, by ROS time or by wall time: make sure the robot stands."""
        why = obs.silence(self.answered_at, self.get_clock().now().nanoseconds, time.monotonic(),
                          self.p["observation_timeout"])
        if why is None:
            return
        self.get_logger().warning(why, throttle_duration_sec=10.0)
        self._publish((0.0, 0.0), False, self.odom)
        self.answered_at = None  # one stop per silence


def main(args: list[str] | None = None) -> int:
    from l2b_nav.learn.planner import ModelError

    # a missing or corrupt model: one line naming the path and the training command, exit status 1
    return run_node(NODE_NAME, PolicyNode, args, fatal=(ModelError,), farewell=PolicyNode.latency_line)


if __name__ == "__main__":
    sys.exit(main())
