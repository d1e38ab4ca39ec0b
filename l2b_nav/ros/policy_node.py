"""policy: runs a trained (L2B-)SARL planner on observed pedestrians; publishes /cmd_vel and /beep.

Subscribes /humans (PointCloud2), /odom (Odometry), /goal (PoseStamped, transient local). Two triggers
(parameter ``trigger``):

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
"""
from __future__ import annotations

import gc
import inspect
import sys
import time
from collections import deque
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from geometry_msgs.msg import Twist
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import Bool

from l2b_nav.ros import conversions as conv
from l2b_nav.ros.crowd_sim_node import CMD_QOS, LATCHED_QOS, OBS_QOS
from l2b_nav.ros.params import (
    BUILTIN_POLICY_DEFAULTS,
    MODEL_KNOB_SPECS,
    MODEL_KNOBS,
    POLICY_SPECS,
    ParameterError,
    declare,
    defaults,
)
from l2b_nav.ros.spin import run_node
from l2b_nav.ros.tracking import VelocityEstimator

NODE_NAME = "policy"
READ_ONLY = ("num_threads", "trigger", "control_rate", "site_memory", "trusting_model_path", "site_trust",
             "site_window", "site_probe", "site_memory_file")
MODEL_PARAMS = ("policy", "beta", "model_path")
GOAL_WAIT_S = 0.5  # wall seconds an observation may wait for the first goal before the robot is stopped
WATCHDOG_PERIOD_S = 0.05  # steady clock: how often silence is checked
CLOCK_CHECK_S = 0.5  # steady clock: how often the node looks for a /clock publisher (use_sim_time not set)
CLOCK_GONE_CHECKS = 2  # consecutive checks without a /clock publisher before going back to wall time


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


@dataclass
class Goal:
    stamp: int
    start: int  # ns: the episode's start for the planner's time (the stamp; arrival if the stamp is 0)
    xy: np.ndarray
    frame: str


def _one_line(exc: Exception) -> str:
    text = str(exc).strip().splitlines()
    return text[0] if text else exc.__class__.__name__


class PolicyNode(Node):
    """Decision maker: /humans + /odom + /goal -> /cmd_vel + /beep."""

    def __init__(self, planner=None, **node_kwargs):
        super().__init__(NODE_NAME, **node_kwargs)
        # Publishers first: they exist even if loading the model takes a while (or fails).
        self.pub_cmd = self.create_publisher(Twist, "cmd_vel", CMD_QOS)
        self.pub_beep = self.create_publisher(Bool, "beep", CMD_QOS)
        values = defaults(NODE_NAME, POLICY_SPECS, BUILTIN_POLICY_DEFAULTS, "policy.yaml")
        self.p = declare(self, POLICY_SPECS, values, read_only=READ_ONLY)
        overrides = getattr(self, "_parameter_overrides", {})  # -p / --params-file / parameter_overrides
        self._sim_time_explicit = "use_sim_time" in overrides
        self._knobs_explicit = {name for name in MODEL_KNOBS if name in overrides}  # the user's: kept on switches
        self._auto_clock = False  # True while this node itself changes use_sim_time
        self._clock_gone = 0
        self._pending = None  # (model key, planner or None, error) loaded by the pre-set callback
        self._site = None  # site_memory: the site's learn.site.SiteMemory, kept across goals and model switches
        self._verdict = None  # the site's verdict last logged
        self._site_saved = None  # site_memory_file: the site's goal count last written (None: not yet)
        self._site_save_error = None  # the last failed write's message, logged once
        self._auto_knobs: set[str] = set()  # knobs the pending set carries because a model switch brought them
        if planner is None:
            planner = self._load(self.p)
        self._install(planner)
        declare(self, MODEL_KNOB_SPECS, self._model_knobs(planner))
        self._apply_knobs()
        self.add_pre_set_parameters_callback(self._pre_set_parameters)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._post_set_parameters)

        self.humans: Humans | None = None
        self.odom: Odom | None = None
        self.goal: Goal | None = None
        self.estimator = VelocityEstimator(self.p["max_human_speed"], self.p["observation_timeout"])
        self.answered_ns = -1  # stamp trigger: latest observation stamp answered
        self.answered_at: tuple[int, float] | None = None  # (ROS ns, steady s) of the latest reply
        self.latencies: deque[float] = deque(maxlen=10_000)  # seconds, observation complete -> published
        self.decisions = self.stops = self.beeps = 0
        self.waiting_since: float | None = None  # wall time an observation started waiting for a goal
        self._said_estimating = False
        self._waiting_stop_sent = False  # rate trigger: the stop for missing inputs went out
        self._observed_stamp = None  # rate trigger: stamp of the last /humans cloud the planner observed
        self.steady = Clock(clock_type=ClockType.STEADY_TIME)
        # The goal subscription first: when a new goal and an observation are ready at once, the
        # executor serves entities in creation order, so the observation is decided with the new goal.
        self.sub_goal = self.create_subscription(conv.PoseStamped, "goal", self._on_goal, LATCHED_QOS)
        self.sub_humans = self.create_subscription(conv.PointCloud2, "humans", self._on_humans, OBS_QOS)
        self.sub_odom = self.create_subscription(conv.Odometry, "odom", self._on_odom, OBS_QOS)
        rate = self.p["control_rate"] or 1.0 / planner.env_cfg.time_step
        self.control_rate = rate
        self.control_timer = self.prewarm_timer = None
        self.tick_lateness: deque[float] = deque(maxlen=10_000)  # seconds, scheduled tick -> its callback
        self.tick_to_publish: deque[float] = deque(maxlen=10_000)  # seconds, scheduled tick -> published
        self.prewarms = self.prewarm_failures = 0
        self._next_tick_ns: int | None = None  # rate trigger on wall time: when the next tick is due
        if self.p["trigger"] != "stamp":  # on the node's clock: ROS time (simulated time under use_sim_time)
            self.control_timer = self.create_timer(1.0 / rate, self._on_control_tick)
            # one-shot, re-armed after every tick to fire `prewarm` seconds before the next one
            self.prewarm_timer = self.create_timer(1.0 / rate, self._on_prewarm, autostart=False)
        self.watchdog = self.create_timer(WATCHDOG_PERIOD_S, self._on_watchdog, clock=self.steady)
        self.report_timer = self.create_timer(self.p["latency_report_period"], self.report_latency, clock=self.steady)
        self.goal_wait_timer = self.create_timer(0.05, self._on_goal_wait, clock=self.steady)
        self.clock_timer = None
        if not self._sim_time_explicit:
            self.clock_timer = self.create_timer(CLOCK_CHECK_S, self._follow_clock, clock=self.steady)
        sim = self._sim_time()
        given = f"{'simulated' if sim else 'wall'} time (use_sim_time:={'true' if sim else 'false'} given)"
        clock = given if self._sim_time_explicit else "wall time, following /clock when a publisher of it appears"
        self.get_logger().info(
            f"{self._model_line()} trigger={self.p['trigger']} control_rate={rate:g} Hz "
            f"cmd_vel_frame={self.p['cmd_vel_frame']} threads={self.p['num_threads']} clock: {clock}")

    # -- model -------------------------------------------------------------------------------------
    def _load(self, p: dict):
        from l2b_nav.learn.planner import load_planner
        planner = load_planner(policy=p["policy"], beta=p["beta"], model_path=p["model_path"] or None,
                               num_threads=p["num_threads"])
        return self._site_robot(planner, p) if p["site_memory"] else planner

    def _site_robot(self, robust, p: dict):
        """The loaded model behind a handover with the site's memory (``site_memory``)."""
        from l2b_nav.learn.handover import TRUSTING_MODEL, model_file
        from l2b_nav.learn.planner import load_planner
        from l2b_nav.learn.site import site_handover

        if not (robust.env_cfg.beep and robust.response_tracking):
            raise ParameterError(f"parameter site_memory=True is invalid with policy={p['policy']!r} "
                                 f"model_path={p['model_path']!r}: it needs an L2B-SARL model with response "
                                 "tracking (e.g. the bundled policy:=l2b_sarl); set site_memory:=false")
        trusting = load_planner(None, None, model_file(p["trusting_model_path"] or TRUSTING_MODEL),
                                num_threads=p["num_threads"])
        if self._site is None:
            self._site = self._open_site(p)
        try:
            return site_handover(robust, trusting, self._site, probe=p["site_probe"])
        except ValueError as exc:
            raise ParameterError(f"parameter trusting_model_path={p['trusting_model_path']!r} is invalid: "
                                 f"{exc}") from None

    def _open_site(self, p: dict):
        """The site's memory: read from ``site_memory_file`` when it exists, else new (and the file written now,
        so a path that cannot be written fails at start, not after the first goal)."""
        from l2b_nav.learn.site import SiteMemory

        path = p["site_memory_file"]
        if path and Path(path).exists():
            try:
                site = SiteMemory.load(path, p["site_trust"], p["site_window"])
            except ValueError as exc:
                raise ParameterError(f"parameter site_memory_file={path!r} is invalid: {exc}") from None
            self.get_logger().info(f"site memory read from {path}: {site.episodes} goals, {site.observed} observed "
                                   "pedestrians")
            self._site_saved = site.episodes
            return site
        site = SiteMemory(p["site_trust"], p["site_window"])
        if path:
            try:
                site.save(path)
            except OSError as exc:
                raise ParameterError(f"parameter site_memory_file={path!r} is invalid: it cannot be written "
                                     f"({exc.strerror or exc}); name a file in a writable folder, or '' to keep "
                                     "the site's memory in this process only") from None
            self._site_saved = site.episodes
        return site

    def _save_site(self, site) -> None:
        """After a goal the site remembered: write ``site_memory_file``; a failed write is logged once and the
        memory kept (the next goal tries again)."""
        path = self.p["site_memory_file"]
        if not path or site.episodes == self._site_saved:
            return
        try:
            site.save(path)
        except OSError as exc:
            message = f"site memory not written to {path} ({exc.strerror or exc}); kept in memory, retried next goal"
            if message != self._site_save_error:
                self.get_logger().error(message)
            self._site_save_error = message
            return
        self._site_saved, self._site_save_error = site.episodes, None

    def destroy_node(self) -> None:
        """The goal in progress joins the site's memory file too (a robot shut down after its last goal)."""
        site = getattr(getattr(self, "planner", None), "site", None)
        if site is not None and self.p["site_memory_file"]:
            self.planner.reset()
            self._save_site(site)
        super().destroy_node()

    def _install(self, planner) -> None:
        self.planner = planner
        cfg = planner.env_cfg
        self.robot_radius, self.v_pref, self.r_b = cfg.robot_radius, cfg.v_pref, cfg.beep_range
        try:
            params = inspect.signature(planner.decide).parameters
            self._decide_takes_ids, self._decide_takes_observe = "ids" in params, "observe" in params
            self._decide_takes_record = self._decide_takes_observe and "record" in params  # side-effect free
        except (TypeError, ValueError):
            self._decide_takes_ids = self._decide_takes_observe = self._decide_takes_record = False
        self._apply_decision_guards()
        self._warm_up()
        self._reset_planner()

    def _apply_decision_guards(self) -> None:
        """The freezing-robot guard and the goal tie-break of the planner (learn.progress; only a changed window
        restarts the guard's history); a planner without them, e.g. a test double, is left as it is."""
        for name in ("stall_window", "goal_tiebreak"):
            if hasattr(self.planner, name):
                setattr(self.planner, name, float(self.p[name]))

    def _model_line(self) -> str:
        meta = getattr(self.planner, "meta", {}) or {}
        return (f"policy={meta.get('policy', self.p['policy'])} beta={meta.get('beta', self.p['beta'])} "
                f"v_pref={self.v_pref} r_b={self.r_b} actions={len(getattr(self.planner, 'actions', []))} "
                f"model={self.p['model_path'] or 'bundled'}" +
                (f" site_memory: trusting_model={self.p['trusting_model_path'] or 'bundled paper-world'} "
                 f"site_trust={self.p['site_trust']:g} site_window={self.p['site_window']} "
                 f"site_probe={str(self.p['site_probe']).lower()} "
                 f"site_memory_file={self.p['site_memory_file'] or '(none)'}"
                 if self.p["site_memory"] else ""))

    def _warm_up(self) -> None:
        """A few throw-away decisions (torch's first calls are slow) so the first real one is on time."""
        cfg = self.planner.env_cfg
        robot = np.array([0.0, -4.0, 0.0, 0.0, cfg.robot_radius, 0.0, 4.0, cfg.v_pref, 0.0, cfg.beep_range])
        humans = np.array([[1.0, 0.0, 0.0, 0.0, cfg.human_radius]] * 5)
        try:
            for _ in range(3):
                self.planner.decide(robot, humans, 0.0)
        except Exception as exc:  # noqa: BLE001 - reported again (and handled) on the first real decision
            self.get_logger().warning(f"planner warm-up failed: {exc}")
        discard = getattr(self.planner, "discard_episode", None)  # a site memory: the warm-up was no goal
        if callable(discard):
            discard()
        gc.collect()
        gc.freeze()  # long-lived objects out of the collector's way: fewer pauses while deciding

    def _reset_planner(self) -> None:
        """A new episode (new goal, restarted stream, new model): the planner forgets who responded to beeps."""
        reset = getattr(self.planner, "reset", None)
        if callable(reset):
            reset()
        site = getattr(self.planner, "site", None)
        if site is not None:
            self._save_site(site)
        if site is not None and site.verdict() != self._verdict:
            self._verdict = site.verdict()
            lo, hi = site.bounds()
            self.get_logger().info(f"site: {self._verdict} ({site.responsive} of {site.observed} observed pedestrians "
                                   f"responsive, 95 % interval [{lo:.3f}, {hi:.3f}], trust {site.trust:g}, "
                                   f"{site.episodes} goals)")

    @staticmethod
    def _model_knobs(planner) -> dict:
        """The model's own value of each :data:`MODEL_KNOBS` parameter (a planner without the setting: what
        a model that predates it did)."""
        return {name: spec.type(getattr(planner, attr, legacy)) for name, (attr, spec, legacy) in MODEL_KNOBS.items()}

    def _apply_knobs(self) -> None:
        for name, (attr, spec, _) in MODEL_KNOBS.items():
            if hasattr(self.planner, attr):
                setattr(self.planner, attr, spec.type(self.get_parameter(name).value))

    # -- parameters --------------------------------------------------------------------------------
    def _pre_set_parameters(self, params: list[Parameter]) -> list[Parameter]:
        """Load the model a policy/beta/model_path change asks for (before validation, so that the new
        model's compliance_prior, response_pooling and beep_outcomes can be set alongside unless the user chose
        assumed_compliance / response_pooling / beep_outcomes)."""
        self._pending, self._auto_knobs = None, set()
        names = {prm.name for prm in params}
        if not names & set(MODEL_PARAMS):
            return params
        new = dict(self.p)
        try:
            for prm in params:
                if prm.name in MODEL_PARAMS:
                    new[prm.name] = POLICY_SPECS[prm.name].check(prm.name, prm.value)
        except ParameterError:
            return params  # rejected by validation (descriptor range or _on_set_parameters)
        key = tuple(new[k] for k in MODEL_PARAMS)
        if key == tuple(self.p[k] for k in MODEL_PARAMS):
            return params
        if new["model_path"] and "beta" in names and "model_path" not in names:
            self._pending = (key, None, f"beta={new['beta']!r} picks a bundled model, but model_path="
                                        f"{new['model_path']!r} is set: set model_path to '' as well")
            return params
        try:
            planner = self._load(new)
        except Exception as exc:  # noqa: BLE001 - a failed load keeps the old model and says why
            self._pending = (key, None, f"model not switched: {_one_line(exc)}")
            return params
        self._pending = (key, planner, None)
        own = self._model_knobs(planner)
        for name, (attr, _, _) in MODEL_KNOBS.items():
            if name not in self._knobs_explicit and name not in names and hasattr(planner, attr):
                self._auto_knobs.add(name)  # the new model's own value, not the user's choice
                params = [*params, Parameter(name, value=own[name])]
        return params

    def _on_set_parameters(self, params):
        from rcl_interfaces.msg import SetParametersResult
        specs = {**POLICY_SPECS, **MODEL_KNOB_SPECS}
        new = dict(self.p)
        for prm in params:
            if prm.name in READ_ONLY:
                return SetParametersResult(successful=False, reason=f"{prm.name} cannot change at run time; "
                                                                    "restart the node with the new value")
            if prm.name in specs:
                try:
                    value = specs[prm.name].check(prm.name, prm.value)
                except ParameterError as exc:
                    return SetParametersResult(successful=False, reason=str(exc))
                if prm.name in new:
                    new[prm.name] = value
        key = tuple(new[k] for k in MODEL_PARAMS)
        if key != tuple(self.p[k] for k in MODEL_PARAMS):
            pending = self._pending
            if pending is None or pending[0] != key:
                return SetParametersResult(successful=False, reason="model not switched: internal error "
                                                                    "(no model loaded for this change)")
            if pending[2] is not None:
                self.get_logger().error(pending[2])
                return SetParametersResult(successful=False, reason=pending[2])
        return SetParametersResult(successful=True)

    def _post_set_parameters(self, params) -> None:
        names = {prm.name for prm in params}
        for prm in params:
            if prm.name in self.p:
                self.p[prm.name] = prm.value
        if "use_sim_time" in names and not self._auto_clock:
            self._sim_time_explicit = True  # the user chose: stop following /clock on our own
        if names & {"stall_window", "goal_tiebreak"}:
            self._apply_decision_guards()
        if names & {"max_human_speed", "observation_timeout"}:
            self.estimator.max_speed = self.p["max_human_speed"]
            self.estimator.forget_s = self.p["observation_timeout"]
        pending, self._pending = self._pending, None
        auto, self._auto_knobs = self._auto_knobs, set()
        switched = pending is not None and pending[1] is not None and bool(names & set(MODEL_PARAMS))
        if switched:
            self._install(pending[1])  # between two decisions: callbacks never run during one
            self.get_logger().info(f"model switched: {self._model_line()}")
        self._knobs_explicit |= (names & set(MODEL_KNOBS)) - auto  # the user's values survive later model switches
        if switched or names & set(MODEL_KNOBS):
            self._apply_knobs()

    # -- clock -------------------------------------------------------------------------------------
    def _sim_time(self) -> bool:
        return bool(self.get_parameter("use_sim_time").value)

    def _trigger(self) -> str:
        t = self.p["trigger"]
        return t if t != "auto" else ("stamp" if self._sim_time() else "rate")

    def _set_sim_time(self, on: bool, why: str) -> None:
        self._auto_clock = True
        try:
            self.set_parameters([Parameter("use_sim_time", value=on)])
        finally:
            self._auto_clock = False
        self.get_logger().info(why.format(trigger=self._trigger()))

    def _follow_clock(self, now_check: bool = False) -> None:
        """use_sim_time not set by the user: follow /clock while a publisher of it exists."""
        if self._sim_time_explicit:
            return
        has_clock = self.count_publishers("/clock") > 0
        if has_clock and not self._sim_time():
            self._clock_gone = 0
            self._set_sim_time(True, "a /clock publisher appeared: following /clock (use_sim_time true, trigger "
                                     "{trigger}); run with -p use_sim_time:=false to stay on wall time")
        elif not has_clock and self._sim_time() and not now_check:
            self._clock_gone += 1
            if self._clock_gone >= CLOCK_GONE_CHECKS:
                self._clock_gone = 0
                self._set_sim_time(False, "no /clock publisher any more: back on wall time (use_sim_time false, "
                                          "trigger {trigger})")
        elif has_clock:
            self._clock_gone = 0

    # -- inputs ------------------------------------------------------------------------------------
    def _on_goal(self, msg) -> None:
        try:
            xy = conv.pose_to_goal(msg)
        except conv.ObservationError as exc:
            self.get_logger().error(f"{exc}: goal ignored", throttle_duration_sec=2.0)
            return
        stamp, frame = conv.to_ns(msg.header.stamp), msg.header.frame_id
        g = self.goal
        if g is not None and g.stamp == stamp and g.frame == frame and np.array_equal(g.xy, xy):
            return  # the same goal again (latched re-delivery)
        start = stamp
        if stamp == 0 and self._trigger() == "rate":  # an unstamped goal (ros2 topic pub): starts on arrival
            start = self.get_clock().now().nanoseconds
        self.goal = Goal(stamp, start, xy, frame)
        self._reset_planner()
        if self._trigger() == "stamp":
            self._decide_stamp()

    def _on_goal_wait(self) -> None:
        if self.waiting_since is not None and time.monotonic() - self.waiting_since >= GOAL_WAIT_S:
            self._decide_stamp()

    def _on_humans(self, msg) -> None:
        stamp = conv.to_ns(msg.header.stamp)
        if self._old(stamp, self.humans):
            return
        try:
            det = conv.cloud_to_detections(msg)
        except conv.ObservationError as exc:
            self._bad_input(stamp, f"{exc}: observation dropped, robot stopped")
            return
        ids = det.ids
        if det.vel is None:
            if not self._said_estimating:
                self._said_estimating = True
                how = "by id" if ids is not None else "by nearest neighbour (no id field)"
                self.get_logger().info(f"/humans has no vx, vy: velocities estimated from consecutive clouds {how}"
                                       + ("" if det.radius is not None else
                                          f", radius {self.p['default_human_radius']} m (no radius field)"))
            vel, ids = self.estimator.update(stamp * 1e-9, det.xy, ids)
            det.vel = vel
        elif ids is None:  # velocities but no ids: nearest-neighbour tracks still tell pedestrians apart
            _, ids = self.estimator.update(stamp * 1e-9, det.xy)
        states = det.humans(self.p["default_human_radius"])
        self.humans = Humans(stamp, time.monotonic(), states, ids, msg.header.frame_id)
        self._maybe_follow_clock()
        if self._trigger() == "stamp":
            self._decide_stamp()

    def _on_odom(self, msg) -> None:
        stamp = conv.to_ns(msg.header.stamp)
        if self._old(stamp, self.odom):
            return
        try:
            pos, vel, yaw = conv.odom_to_robot(msg)
        except conv.ObservationError as exc:
            self._bad_input(stamp, f"{exc}: observation dropped, robot stopped")
            return
        self.odom = Odom(stamp, time.monotonic(), pos, vel, yaw, msg.header.frame_id)
        self._maybe_follow_clock()
        if self._trigger() == "stamp":
            self._decide_stamp()

    def _maybe_follow_clock(self) -> None:
        if not self._sim_time_explicit and not self._sim_time():
            self._follow_clock(now_check=True)  # before deciding on this input with the wrong clock

    def _bad_input(self, stamp: int, line: str) -> None:
        self.get_logger().error(line, throttle_duration_sec=2.0)
        if self._trigger() == "stamp":
            self._reply_stop(stamp)
        else:
            self.humans = self.odom = None  # no decision on older data until good inputs arrive again
            self._stop()

    def _old(self, stamp: int, latest) -> bool:
        """True for an input to ignore: already answered (stamp trigger) or not newer than the latest one
        of its topic (rate trigger). Stamps far behind mean a restarted source: start over."""
        if self._trigger() == "stamp":
            ref = self.answered_ns
        elif latest is None:
            return False
        else:
            ref = latest.stamp
        if stamp > ref:
            return False
        return not self._time_jumped_back(stamp, ref)

    def _time_jumped_back(self, stamp: int, ref: int) -> bool:
        """Stamps far behind the last ones: the source restarted (e.g. a new crowd_sim). Start over."""
        if ref - stamp <= self.p["observation_timeout"] * 1e9:
            return False
        self.get_logger().info(f"observation stamps jumped back by {(ref - stamp) * 1e-9:.2f} s "
                               "(source restarted?): starting over")
        self.answered_ns, self.humans, self.odom = -1, None, None
        self.estimator.reset()
        self._reset_planner()
        if self.goal is not None and self.goal.stamp > stamp:
            self.goal = None  # from before the restart; the new source publishes its own (latched)
        return True

    # -- checks shared by both triggers ------------------------------------------------------------
    def _frames_differ(self, h: Humans, o: Odom, g: Goal) -> str | None:
        for what, frame in (("/humans", h.frame), ("/goal", g.frame)):
            if frame != o.frame:
                return (f"frames differ: {what} is in {frame!r} but /odom in {o.frame!r} (the policy has no TF; "
                        "publish /humans, /odom and /goal in one frame): robot stopped")
        return None

    def _stale(self, items, now_ros: int, now_steady: float, future: bool = False) -> str | None:
        """A reason if any (name, stamp, arrival) input is older than observation_timeout (ROS or wall);
        with ``future``, also if it is stamped that far ahead of the ROS clock (clocks that disagree)."""
        limit = self.p["observation_timeout"]
        for name, stamp, arrival in items:
            age = (now_ros - stamp) * 1e-9
            wall = now_steady - arrival
            if age > limit or (future and age < -limit):
                hint = "" if self._sim_time() else \
                    " (with crowd_sim, which stamps with simulated time, run with -p use_sim_time:=true)"
                return (f"stale observation: {name} is {age:.3g} s old by its stamp (> observation_timeout="
                        f"{limit} s): robot stopped{hint}" if age > 0 else
                        f"{name} is stamped {-age:.3g} s in the future (clocks disagree): robot stopped")
            if wall > limit:
                return (f"stale observation: {name} arrived {wall:.3g} s ago (wall time, > observation_timeout="
                        f"{limit} s): robot stopped")
        return None

    def _decide(self, robot: np.ndarray, humans: np.ndarray, t: float, ids, observe: bool = True):
        """``observe``: the cloud is new since the last decision (only then does the planner score the
        pedestrians' response to its last beep; a rate trigger may decide twice on one cloud)."""
        if self._decide_takes_observe:
            return self.planner.decide(robot, humans, t, ids=ids, observe=observe)
        if self._decide_takes_ids:
            return self.planner.decide(robot, humans, t, ids=ids)
        return self.planner.decide(robot, humans, t)

    def _robot(self, o: Odom, g: Goal) -> np.ndarray:
        return np.array([o.pos[0], o.pos[1], o.vel[0], o.vel[1], self.robot_radius, g.xy[0], g.xy[1],
                         self.v_pref, 0.0, self.r_b])

    # -- stamp trigger -----------------------------------------------------------------------------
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
        why = self._frames_differ(h, o, g)
        if why is None and g.stamp > stamp:
            why = "observation is older than the current goal: robot stopped"
        if why is None:
            why = self._stale([("the observation", stamp, min(h.arrival, o.arrival))],
                              self.get_clock().now().nanoseconds, time.monotonic())
        if why is not None:
            log.warning(why, throttle_duration_sec=5.0)
            self._reply_stop(stamp)
            return
        try:
            d = self._decide(self._robot(o, g), h.states, (stamp - g.start) * 1e-9, h.ids)
            vx, vy, beep = float(d.vx), float(d.vy), bool(d.beep)
        except Exception as exc:  # noqa: BLE001 - any failure must stop the robot, not the node
            log.error(f"decision failed ({exc.__class__.__name__}: {exc}): robot stopped", throttle_duration_sec=5.0)
            self._reply_stop(stamp)
            return
        self._publish(vx, vy, beep, o.yaw)
        self.answered_ns = max(self.answered_ns, stamp)
        self.waiting_since = None
        self._count(t0, beep)

    def _reply_stop(self, stamp: int) -> None:
        self._stop()
        self.answered_ns = max(self.answered_ns, stamp)
        self.waiting_since = None

    # -- rate trigger ------------------------------------------------------------------------------
    def _on_control_tick(self) -> None:
        if self._trigger() != "rate":
            self._next_tick_ns = None  # lateness is measured again from the next rate tick on
            return
        t0 = time.perf_counter()
        now = self.get_clock().now().nanoseconds
        late = None  # wall time only (simulated time runs at another rate); not across a clock switch
        if self._next_tick_ns is not None and not self._sim_time():
            late = max(0, now - self._next_tick_ns) * 1e-9
        n = len(self.latencies)
        try:
            self._control_tick(t0)
        finally:
            until = self.control_timer.time_until_next_call()
            self._arm_prewarm(until)
            self._next_tick_ns = None if until is None or self._sim_time() else \
                self.get_clock().now().nanoseconds + until  # the next tick's scheduled time
        if late is not None and len(self.latencies) > n:  # a decision went out: scheduled tick -> publication
            self.tick_lateness.append(late)
            self.tick_to_publish.append(late + self.latencies[-1])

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
        if self._trigger() != "rate" or h is None or o is None or g is None or not self._decide_takes_record:
            return
        try:
            humans, t = self._at(h, g, self.get_clock().now().nanoseconds + int(self.p["prewarm"] * 1e9))
            self.planner.decide(self._robot(o, g), humans, t, ids=h.ids, observe=False, record=False)
            self.prewarms += 1
        except Exception:  # noqa: BLE001 - the tick itself decides (and reports) on these inputs
            self.prewarm_failures += 1

    @staticmethod
    def _at(h: Humans, g: Goal, now_ns: int) -> tuple[np.ndarray, float]:
        """The pedestrians predicted forward from their stamp to ``now_ns`` at their velocities, and the
        episode time then (from the goal's start)."""
        humans = h.states.copy()
        humans[:, :2] += humans[:, 2:4] * max(0.0, (now_ns - h.stamp) * 1e-9)
        return humans, max(0.0, (now_ns - g.start) * 1e-9)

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
        now_ros, now_steady = self.get_clock().now().nanoseconds, time.monotonic()
        why = self._frames_differ(h, o, g) or self._stale([("/humans", h.stamp, h.arrival),
                                                           ("/odom", o.stamp, o.arrival)], now_ros, now_steady,
                                                          future=True)
        if why is not None:
            log.warning(why, throttle_duration_sec=5.0)
            self._stop()
            return
        humans, t = self._at(h, g, now_ros)
        try:
            fresh = h.stamp != self._observed_stamp
            self._observed_stamp = h.stamp
            d = self._decide(self._robot(o, g), humans, t, h.ids, fresh)
            vx, vy, beep = float(d.vx), float(d.vy), bool(d.beep)
        except Exception as exc:  # noqa: BLE001 - any failure must stop the robot, not the node
            log.error(f"decision failed ({exc.__class__.__name__}: {exc}): robot stopped", throttle_duration_sec=5.0)
            self._stop()
            return
        self._publish(vx, vy, beep, o.yaw)
        self._count(t0, beep)

    # -- outputs -----------------------------------------------------------------------------------
    def _publish(self, vx: float, vy: float, beep: bool, yaw: float = 0.0) -> None:
        cmd = Twist()
        if self.p["cmd_vel_frame"] == "body":
            vx, vy = conv.rotate(vx, vy, -yaw)  # REP 103: the robot's own frame
        cmd.linear.x, cmd.linear.y = vx, vy
        self.pub_cmd.publish(cmd)
        self.pub_beep.publish(Bool(data=beep))
        self.answered_at = (self.get_clock().now().nanoseconds, time.monotonic())

    def _stop(self) -> None:
        self.stops += 1
        self._publish(0.0, 0.0, False)
        self.answered_at = None  # the robot stands: nothing left for the watchdog to stop

    def _count(self, t0: float, beep: bool) -> None:
        self.latencies.append(time.perf_counter() - t0)
        self.decisions += 1
        self.beeps += int(beep)

    def _on_watchdog(self) -> None:
        """No reply for observation_timeout, by ROS time or by wall time: make sure the robot stands."""
        if self.answered_at is None:
            return
        ros_ns, steady = self.answered_at
        limit = self.p["observation_timeout"]
        ros_silence = (self.get_clock().now().nanoseconds - ros_ns) * 1e-9
        wall_silence = time.monotonic() - steady
        if ros_silence > limit or wall_silence > limit:
            which = f"{wall_silence:.2f} s wall time" if wall_silence > limit else f"{ros_silence:.2f} s ROS time"
            self.get_logger().warning(f"no observation for {which} (> observation_timeout={limit} s): robot "
                                      "stopped", throttle_duration_sec=10.0)
            self.pub_cmd.publish(Twist())
            self.pub_beep.publish(Bool(data=False))
            self.answered_at = None  # one stop per silence

    # -- latency -----------------------------------------------------------------------------------
    def latency_stats(self) -> dict:
        lat = np.array(self.latencies) * 1e3
        if lat.size == 0:
            return {"decisions": 0}
        out = {"decisions": int(lat.size), "p50_ms": float(np.percentile(lat, 50)),
               "p99_ms": float(np.percentile(lat, 99)), "max_ms": float(lat.max())}
        if self.tick_lateness:  # rate trigger on wall time: how late the tick's callback began, and end to end
            for key, values in (("tick_late", self.tick_lateness), ("tick_to_publish", self.tick_to_publish)):
                ms = np.array(values) * 1e3
                out.update({f"{key}_p{q}_ms": float(np.percentile(ms, q)) for q in (50, 99)})
            out.update(prewarms=self.prewarms, prewarm_failures=self.prewarm_failures)
        return out

    def latency_line(self) -> str | None:
        s = self.latency_stats()
        if not s["decisions"]:
            return None
        return (f"decision latency p50 {s['p50_ms']:.2f} ms, p99 {s['p99_ms']:.2f} ms over the last "
                f"{s['decisions']} decisions ({self.decisions} decisions, {self.beeps} beeps, {self.stops} stops "
                "in total)")

    def report_latency(self) -> None:
        line = self.latency_line()
        if line:
            self.get_logger().info(line)


def main(args: list[str] | None = None) -> int:
    from l2b_nav.learn.planner import ModelError

    # a missing or corrupt model: one line naming the path and the training command, exit status 1
    return run_node(NODE_NAME, PolicyNode, args, fatal=(ModelError,), farewell=PolicyNode.latency_line)


if __name__ == "__main__":
    sys.exit(main())
