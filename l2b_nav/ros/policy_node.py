"""policy: runs a trained (L2B-)SARL planner on observed pedestrians; publishes /cmd_vel and /beep.

Subscribes /humans (PointCloud2), /odom (Odometry), /goal (PoseStamped, transient local). For every
observation stamp for which it holds both humans and odometry it publishes exactly one /cmd_vel
(Twist, map-frame linear.x/y) and one /beep (Bool). Without a goal, with a stale or malformed
observation, or when the decision fails, that reply is a stop and no beep, with a throttled log
saying why. Episode time for the planner is the observation stamp minus the goal stamp.
"""
from __future__ import annotations

import gc
import sys
import time
from collections import deque

import numpy as np
from geometry_msgs.msg import Twist
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from std_msgs.msg import Bool

from l2b_nav.ros import conversions as conv
from l2b_nav.ros.crowd_sim_node import CMD_QOS, LATCHED_QOS, OBS_QOS
from l2b_nav.ros.params import BUILTIN_POLICY_DEFAULTS, POLICY_SPECS, ParameterError, declare, defaults
from l2b_nav.ros.spin import run_node

NODE_NAME = "policy"
READ_ONLY = ("policy", "beta", "model_path", "num_threads")
GOAL_WAIT_S = 0.5  # wall seconds an observation may wait for the first goal before the robot is stopped


class PolicyNode(Node):
    """Decision maker: one reply (cmd_vel + beep) per observation stamp."""

    def __init__(self, planner=None, **node_kwargs):
        super().__init__(NODE_NAME, **node_kwargs)
        # Publishers first: they exist even if loading the model takes a while (or fails).
        self.pub_cmd = self.create_publisher(Twist, "cmd_vel", CMD_QOS)
        self.pub_beep = self.create_publisher(Bool, "beep", CMD_QOS)
        values = defaults(NODE_NAME, POLICY_SPECS, BUILTIN_POLICY_DEFAULTS, "policy.yaml")
        self.p = declare(self, POLICY_SPECS, values, read_only=READ_ONLY)
        if planner is None:
            from l2b_nav.learn.planner import load_planner
            planner = load_planner(policy=self.p["policy"], beta=self.p["beta"],
                                   model_path=self.p["model_path"] or None, num_threads=self.p["num_threads"])
        self.planner = planner
        cfg = planner.env_cfg
        self._warm_up()
        self.robot_radius, self.v_pref, self.r_b = cfg.robot_radius, cfg.v_pref, cfg.beep_range
        self.add_on_set_parameters_callback(self._on_set_parameters)

        self.humans: tuple[int, np.ndarray] | None = None
        self.odom: tuple[int, np.ndarray, np.ndarray] | None = None
        self.goal: tuple[int, np.ndarray] | None = None
        self.answered_ns = -1  # latest observation stamp answered
        self.answered_ros_ns: int | None = None  # ROS time when it was answered
        self.latencies: deque[float] = deque(maxlen=10_000)  # seconds, observation complete -> published
        self.decisions = self.stops = self.beeps = 0
        self.waiting_since: float | None = None  # wall time an observation started waiting for a goal
        # The goal subscription first: when a new goal and an observation are ready at once, the
        # executor serves entities in creation order, so the observation is decided with the new goal.
        self.sub_goal = self.create_subscription(conv.PoseStamped, "goal", self._on_goal, LATCHED_QOS)
        self.sub_humans = self.create_subscription(conv.PointCloud2, "humans", self._on_humans, OBS_QOS)
        self.sub_odom = self.create_subscription(conv.Odometry, "odom", self._on_odom, OBS_QOS)
        self.watchdog = self.create_timer(self.p["observation_timeout"], self._on_watchdog)
        self.report_timer = self.create_timer(self.p["latency_report_period"], self.report_latency,
                                              clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.goal_wait_timer = self.create_timer(0.05, self._on_goal_wait,
                                                 clock=Clock(clock_type=ClockType.STEADY_TIME))
        meta = getattr(planner, "meta", {}) or {}
        self.get_logger().info(
            f"policy={meta.get('policy', self.p['policy'])} beta={meta.get('beta', self.p['beta'])} "
            f"v_pref={self.v_pref} r_b={self.r_b} actions={len(getattr(planner, 'actions', []))} "
            f"threads={self.p['num_threads']} model={self.p['model_path'] or 'bundled'}")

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
        gc.collect()
        gc.freeze()  # long-lived objects out of the collector's way: fewer pauses while deciding

    def _on_set_parameters(self, params):
        from rcl_interfaces.msg import SetParametersResult
        for prm in params:
            if prm.name in POLICY_SPECS:
                try:
                    POLICY_SPECS[prm.name].check(prm.name, prm.value)
                except ParameterError as exc:
                    return SetParametersResult(successful=False, reason=str(exc))
        for prm in params:
            if prm.name in self.p:
                self.p[prm.name] = prm.value
        return SetParametersResult(successful=True)

    # -- inputs ------------------------------------------------------------------------------------
    def _on_goal(self, msg) -> None:
        try:
            self.goal = (conv.to_ns(msg.header.stamp), conv.pose_to_goal(msg))
        except conv.ObservationError as exc:
            self.get_logger().error(f"{exc}: goal ignored", throttle_duration_sec=2.0)
            return
        self._maybe_decide()

    def _on_goal_wait(self) -> None:
        if self.waiting_since is not None and time.monotonic() - self.waiting_since >= GOAL_WAIT_S:
            self._maybe_decide()

    def _on_humans(self, msg) -> None:
        got = self._convert(msg, conv.cloud_to_humans)
        if got is not None:
            self.humans = got
            self._maybe_decide()

    def _on_odom(self, msg) -> None:
        got = self._convert(msg, conv.odom_to_robot)
        if got is not None:
            stamp, (pos, vel) = got
            self.odom = (stamp, pos, vel)
            self._maybe_decide()

    def _convert(self, msg, convert):
        """(stamp, convert(msg)) for a new observation; None for an old or malformed one (then: stop)."""
        stamp = conv.to_ns(msg.header.stamp)
        if stamp <= self.answered_ns and not self._time_jumped_back(stamp):
            return None
        try:
            return stamp, convert(msg)
        except conv.ObservationError as exc:
            self.get_logger().error(f"{exc}: observation dropped, robot stopped", throttle_duration_sec=2.0)
            self._reply_stop(stamp)
            return None

    def _time_jumped_back(self, stamp: int) -> bool:
        """Stamps far behind the last answered one: the source restarted (e.g. a new crowd_sim). Start over."""
        if self.answered_ns - stamp <= self.p["observation_timeout"] * 1e9:
            return False
        self.get_logger().info(f"observation stamps jumped back by {(self.answered_ns - stamp) * 1e-9:.2f} s "
                               "(source restarted?): starting over")
        self.answered_ns, self.humans, self.odom = -1, None, None
        if self.goal is not None and self.goal[0] > stamp:
            self.goal = None  # from before the restart; the new source publishes its own (latched)
        return True

    # -- decisions ---------------------------------------------------------------------------------
    def _maybe_decide(self) -> None:
        if self.humans is None or self.odom is None or self.humans[0] != self.odom[0] \
                or self.humans[0] <= self.answered_ns:
            return
        t0 = time.perf_counter()
        stamp, humans = self.humans
        _, pos, vel = self.odom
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
        goal_ns, goal = self.goal
        if goal_ns > stamp:
            log.warning("observation is older than the current goal: robot stopped", throttle_duration_sec=5.0)
            self._reply_stop(stamp)
            return
        age = (self.get_clock().now().nanoseconds - stamp) * 1e-9
        if age > self.p["observation_timeout"]:
            hint = "" if self.get_parameter("use_sim_time").value else \
                " (with crowd_sim, which stamps with simulated time, run with -p use_sim_time:=true)"
            log.warning(f"stale observation ({age:.3g} s old > observation_timeout="
                        f"{self.p['observation_timeout']} s): robot stopped{hint}", throttle_duration_sec=5.0)
            self._reply_stop(stamp)
            return
        robot = np.array([pos[0], pos[1], vel[0], vel[1], self.robot_radius, goal[0], goal[1], self.v_pref, 0.0,
                          self.r_b])
        try:
            d = self.planner.decide(robot, humans, (stamp - goal_ns) * 1e-9)
            vx, vy, beep = float(d.vx), float(d.vy), bool(d.beep)
        except Exception as exc:  # noqa: BLE001 - any failure must stop the robot, not the node
            log.error(f"decision failed ({exc.__class__.__name__}: {exc}): robot stopped",
                      throttle_duration_sec=5.0)
            self._reply_stop(stamp)
            return
        self._publish(stamp, vx, vy, beep)
        self.latencies.append(time.perf_counter() - t0)
        self.decisions += 1
        self.beeps += int(beep)

    def _publish(self, stamp: int, vx: float, vy: float, beep: bool) -> None:
        cmd = Twist()
        cmd.linear.x, cmd.linear.y = vx, vy
        self.pub_cmd.publish(cmd)
        self.pub_beep.publish(Bool(data=beep))
        self.answered_ns = max(self.answered_ns, stamp)
        self.waiting_since = None
        self.answered_ros_ns = self.get_clock().now().nanoseconds

    def _reply_stop(self, stamp: int) -> None:
        self.stops += 1
        self._publish(stamp, 0.0, 0.0, False)

    def _on_watchdog(self) -> None:
        """No fresh observation answered for observation_timeout (ROS time): make sure the robot stands."""
        if self.answered_ros_ns is None:
            return
        now = self.get_clock().now().nanoseconds
        if (now - self.answered_ros_ns) * 1e-9 > self.p["observation_timeout"]:
            self.get_logger().warning(f"no observation for more than observation_timeout="
                                      f"{self.p['observation_timeout']} s: robot stopped", throttle_duration_sec=10.0)
            self.pub_cmd.publish(Twist())
            self.pub_beep.publish(Bool(data=False))
            self.answered_ros_ns = None  # one stop per silence

    # -- latency -----------------------------------------------------------------------------------
    def latency_stats(self) -> dict:
        lat = np.array(self.latencies) * 1e3
        if lat.size == 0:
            return {"decisions": 0}
        return {"decisions": int(lat.size), "p50_ms": float(np.percentile(lat, 50)),
                "p99_ms": float(np.percentile(lat, 99)), "max_ms": float(lat.max())}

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
