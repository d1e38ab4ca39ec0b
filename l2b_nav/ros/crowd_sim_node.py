"""crowd_sim: the l2b_nav crowd simulator (unchanged) behind ROS 2 topics.

Publishes  /humans (PointCloud2), /odom (Odometry), /goal (PoseStamped, transient local),
           /crowd_sim/markers (MarkerArray), /clock (simulated time), /crowd_sim/episode (JSON lines).
Subscribes /cmd_vel (Twist, or TwistStamped with ``cmd_vel_stamped``: linear.x/y in the robot's body frame,
REP 103, or in frame_id with cmd_vel_frame world; angular.z turns the holonomic robot; with kinematics unicycle,
linear.x and angular.z drive the differential drive), /beep (Bool).  Service /crowd_sim/reset.
/odom (REP 105): pose and yaw in frame_id, twist in the body frame; the robot faces its goal at the
start of every episode and turns only by angular.z.

Modes: ``lockstep`` publishes an observation, then steps once a /cmd_vel and a /beep arrived for it
(or after ``cmd_timeout`` wall seconds with a stop and a warning): deterministic, equal to the offline
evaluator case by case. ``realtime`` steps on a wall-clock timer at real_time_factor / time_step Hz
(times ``substeps``: the world then moves in time_step / substeps steps and a beep lasts time_step)
with the latest command; a command older than ``cmd_timeout`` stops the robot.
"""
from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

import numpy as np
from geometry_msgs.msg import Twist, TwistStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock as ClockMsg
from std_msgs.msg import Bool, ColorRGBA, Header, String
from std_srvs.srv import Trigger
from visualization_msgs.msg import Marker, MarkerArray

from l2b_nav.ros import conversions as conv
from l2b_nav.ros.params import (
    BUILTIN_SIM_DEFAULTS,
    ENV_SPECS,
    SIM_SPECS,
    ParameterError,
    declare,
    defaults,
    env_config,
)
from l2b_nav.ros.spin import run_node
from l2b_nav.sim.config import EnvConfig
from l2b_nav.sim.scenario import case_rng, circle_crossing
from l2b_nav.sim.world import World

NODE_NAME = "crowd_sim"
READ_ONLY = ("mode", "real_time_factor", "first_case", "frame_id", "substeps", "cmd_vel_stamped")
BODY_FRAME = "base_link"

def _qos(depth: int, durability: DurabilityPolicy = DurabilityPolicy.VOLATILE) -> QoSProfile:
    """A reliable keep-last profile; every topic here differs only in depth and durability."""
    return QoSProfile(depth=depth, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                      durability=durability)


# QoS, chosen on purpose (see README, "Topics and services"):
#: observations: reliable so that lockstep never loses one; volatile (stale data is useless); small queue.
OBS_QOS = _qos(5)
#: goal: latched (transient local, depth 1) so late joiners get the current goal.
LATCHED_QOS = _qos(1, DurabilityPolicy.TRANSIENT_LOCAL)
#: episode records: reliable + transient local with history, so a late listener still gets recent lines.
EPISODE_QOS = _qos(100, DurabilityPolicy.TRANSIENT_LOCAL)
#: /clock: only the latest time matters; reliable publisher also matches best-effort subscribers.
CLOCK_QOS = _qos(1)
#: commands: reliable, volatile, depth 10 (the usual cmd_vel profile, compatible with teleop tools).
CMD_QOS = _qos(10)
#: markers: latest only, for RViz (built only while someone subscribes).
MARKER_QOS = _qos(1)

SETTLE_S = 0.3  # lockstep: wall seconds between discovering the policy and the first observation
GOAL_LEAD_S = 0.01  # lockstep: wall seconds between a new episode's goal and its first observation


class CrowdSimNode(Node):
    """Runs ``l2b_nav.sim.World`` episodes over the test cases first_case, first_case + 1, ..."""

    def __init__(self, **node_kwargs):
        super().__init__(NODE_NAME, **node_kwargs)
        specs = {**ENV_SPECS, **SIM_SPECS}
        values = defaults(NODE_NAME, specs, {**EnvConfig().to_dict(), **BUILTIN_SIM_DEFAULTS}, "crowd_sim.yaml")
        self.p = declare(self, specs, values, read_only=READ_ONLY)
        try:
            self.cfg = env_config(self.p)
        except ValueError as exc:
            raise ParameterError(str(exc)) from None
        self.add_on_set_parameters_callback(self._on_set_parameters)

        self.pub_humans = self.create_publisher(conv.PointCloud2, "humans", OBS_QOS)
        self.pub_odom = self.create_publisher(conv.Odometry, "odom", OBS_QOS)
        self.pub_goal = self.create_publisher(conv.PoseStamped, "goal", LATCHED_QOS)
        self.pub_markers = self.create_publisher(MarkerArray, "crowd_sim/markers", MARKER_QOS)
        self.pub_clock = self.create_publisher(ClockMsg, "clock", CLOCK_QOS)
        self.pub_episode = self.create_publisher(String, "crowd_sim/episode", EPISODE_QOS)
        # one type per topic: Twist, or TwistStamped when the policy publishes that (cmd_vel_stamped on both)
        cmd_type = TwistStamped if self.p["cmd_vel_stamped"] else Twist
        self.sub_cmd = self.create_subscription(cmd_type, "cmd_vel", self._on_cmd, CMD_QOS)
        self.sub_beep = self.create_subscription(Bool, "beep", self._on_beep, CMD_QOS)
        self.srv_reset = self.create_service(Trigger, "crowd_sim/reset", self._on_reset)

        self.world: World | None = None
        self.episode = -1  # index of the current episode (0-based), -1 before the first
        self.case = -1
        self.finished = 0  # episodes that ended with an outcome
        self.results: list[dict] = []
        self.sim_ns = 0  # simulated clock [ns]
        self.episode_start_ns = 0
        self.obs_ns: int | None = None  # stamp of the observation awaiting a command (lockstep)
        self.obs_wall = 0.0
        self.cmd = np.zeros(2)  # linear.x, linear.y as received (body frame by default)
        self.cmd_wz = 0.0  # angular.z [rad/s]
        self.yaw = 0.0  # robot heading in frame_id
        self.cmd_wall = -math.inf
        self.got_cmd = self.got_beep = False
        self.beep = False
        self.beep_left = 0  # realtime: substeps the latest beep still lasts
        self.timeouts = 0
        self.markers_cleared = False
        self.wall_clock = Clock(clock_type=ClockType.STEADY_TIME)
        self.started = False
        self.first_obs_due: float | None = None
        self._ready_since: float | None = None

        if self.p["mode"] == "lockstep":
            self.timer = self.create_timer(0.005, self._lockstep_tick, clock=self.wall_clock)
        else:
            period = self.cfg.time_step / self.p["substeps"] / self.p["real_time_factor"]
            self.timer = self.create_timer(period, self._realtime_tick, clock=self.wall_clock)
            self._start_next()
        self.get_logger().info(
            f"mode={self.p['mode']} N={self.cfg.num_humans} time_step={self.cfg.time_step} "
            f"episodes={self.p['episodes'] or 'forever'} first_case={self.p['first_case']}"
            + (f" real_time_factor={self.p['real_time_factor']} substeps={self.p['substeps']}"
               if self.p["mode"] == "realtime" else ""))

    # -- parameters --------------------------------------------------------------------------------
    def _on_set_parameters(self, params) -> SetParametersResult:
        new = dict(self.p)
        for prm in params:
            if prm.name in READ_ONLY:
                return SetParametersResult(successful=False, reason=f"{prm.name} cannot change at run time; "
                                                                    "restart the node with the new value")
            if prm.name in new:
                try:
                    new[prm.name] = ({**ENV_SPECS, **SIM_SPECS})[prm.name].check(prm.name, prm.value)
                except ParameterError as exc:
                    return SetParametersResult(successful=False, reason=str(exc))
        try:
            cfg = env_config(new)
        except ValueError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        self.p, self.cfg = new, cfg
        self.get_logger().info("parameters changed: " + ", ".join(f"{q.name}={q.value!r}" for q in params)
                               + " (environment changes apply from the next episode)")
        return SetParametersResult(successful=True)

    # -- episodes ----------------------------------------------------------------------------------
    def _start_next(self) -> None:
        if self.world is not None and not self.world.done:
            self.get_logger().info(f"episode {self.episode} (case {self.case}) aborted at t={self.world.time:.2f} s")
        self.episode += 1
        self.case = self.p["first_case"] + self.episode
        cfg = self.cfg
        try:
            scenario = circle_crossing(cfg, case_rng("test", self.case))
        except RuntimeError as exc:  # e.g. too many humans for the circle: say so, stay up, idle
            self.world = None
            self.get_logger().error(f"cannot start episode {self.episode} (case {self.case}): {exc}; idle "
                                    "(change the parameters and call crowd_sim/reset)")
            return
        world_cfg = cfg
        if self.p["mode"] == "realtime" and self.p["substeps"] > 1:  # finer world steps, same scenario
            world_cfg = cfg.replace(time_step=cfg.time_step / self.p["substeps"])
        self.world = World(world_cfg, scenario, record=bool(self.p["plots_dir"]))
        start, goal = self.world.robot_pos, self.world.robot_goal
        self.yaw = math.atan2(goal[1] - start[1], goal[0] - start[0])  # facing the goal
        if self.episode > 0:
            self.sim_ns += round(cfg.time_step * 1e9)  # the first observation is strictly after the last
        self.episode_start_ns = self.sim_ns
        self.obs_ns = None
        self.markers_cleared = False
        self.pub_goal.publish(conv.goal_to_pose(self.world.robot_goal, self._header(self.sim_ns)))
        if self.p["mode"] == "lockstep":
            # Give the latched goal a head start over the first observation of the episode: the
            # policy must use this episode's goal from its first decision on (determinism).
            self.first_obs_due = time.monotonic() + GOAL_LEAD_S
        else:
            self._publish_observation()

    def _header(self, ns: int) -> Header:
        return Header(stamp=conv.to_time(ns), frame_id=self.p["frame_id"])

    def _publish_observation(self) -> None:
        w = self.world
        self.sim_ns = self.episode_start_ns + round(w.time * 1e9)
        header = self._header(self.sim_ns)
        self.pub_clock.publish(ClockMsg(clock=header.stamp))
        omega = w.robot_omega if w.cfg.unicycle else 0.0  # the executed turn rate of the last step
        self.pub_odom.publish(conv.robot_to_odom(w.robot_pos, w.robot_vel, header, self.yaw, BODY_FRAME, omega))
        humans, ids = w.observe()  # once per step: the world's state, or what its sensor gives (sense.sensor)
        self.pub_humans.publish(conv.humans_to_cloud(humans, header, ids))
        if self.pub_markers.get_subscription_count() > 0:
            self.pub_markers.publish(self._markers(header))
        self.obs_ns, self.obs_wall = self.sim_ns, time.monotonic()
        self.got_cmd = self.got_beep = False

    def _step(self, vx: float, vy: float, beep: bool, wz: float = 0.0) -> None:
        """One simulation step with the command (vx, vy) as received (see cmd_vel_frame) and turn rate wz; a unicycle
        world (``kinematics: unicycle``) drives the differential drive with (linear.x, angular.z)."""
        w = self.world
        if w.cfg.unicycle:  # a differential drive: linear.x along the heading and angular.z (linear.y ignored)
            res = w.step(vx, wz, beep)
            self.yaw = w.robot_theta
        else:
            if self.p["cmd_vel_frame"] == "body":
                vx, vy = conv.rotate(vx, vy, self.yaw)  # body -> frame_id with the yaw the policy was shown
            res = w.step(vx, vy, beep)
            if wz:
                self.yaw = math.remainder(self.yaw + wz * w.cfg.time_step, math.tau)
        self.obs_ns = None
        if res.outcome is None:
            self._publish_observation()
            return
        self.sim_ns = self.episode_start_ns + round(w.time * 1e9)
        header = self._header(self.sim_ns)
        self.pub_clock.publish(ClockMsg(clock=header.stamp))
        if self.pub_markers.get_subscription_count() > 0:
            self.pub_markers.publish(self._markers(header))
        self._finish_episode()

    def _finish_episode(self) -> None:
        w, m = self.world, self.world.metrics
        rec = {"episode": self.episode, "case": self.case, "result": m.outcome, "time": round(m.time, 6),
               "beeps": m.beeps, "min_separation": round(m.min_separation, 6) if math.isfinite(m.min_separation)
               else None, "path_length": round(m.path_length, 6), "steps": m.steps, "humans": w.cfg.num_humans,
               "cmd_timeouts": self.timeouts}
        self.timeouts = 0
        self.results.append(rec)
        if self.p["plots_dir"]:  # before the record: whoever waits for the record finds the figure
            self._save_plot()
        self.pub_episode.publish(String(data=json.dumps(rec)))
        self.finished += 1
        sep = "-" if rec["min_separation"] is None else f"{rec['min_separation']:.3f} m"
        self.get_logger().info(f"episode {self.episode} case {self.case}: {m.outcome} t={m.time:.2f} s "
                               f"beeps={m.beeps} min_sep={sep} path={m.path_length:.2f} m")
        n = self.p["episodes"]
        if n and self.finished >= n:
            self.world = None
            self.get_logger().info(f"finished {self.finished} episode(s); idle (call crowd_sim/reset for more)")
            return
        self._start_next()

    def _save_plot(self) -> None:
        try:
            from l2b_nav.sim.render import save_png
            out = Path(self.p["plots_dir"])
            out.mkdir(parents=True, exist_ok=True)
            save_png(self.world, out / f"episode_{self.episode:04d}_case_{self.case}.png")
        except Exception as exc:  # a figure must never stop the simulation
            self.get_logger().warning(f"could not write trajectory figure: {exc}")

    def _on_reset(self, request, response):
        self.started = True
        self._start_next()
        response.success = self.world is not None
        response.message = f"episode {self.episode} case {self.case} " + \
            ("started" if response.success else "could not start (see the log)")
        return response

    # -- commands ----------------------------------------------------------------------------------
    def _on_cmd(self, msg: Twist | TwistStamped) -> None:
        twist = msg.twist if isinstance(msg, TwistStamped) else msg
        vx, vy, wz = twist.linear.x, twist.linear.y, twist.angular.z
        if not (math.isfinite(vx) and math.isfinite(vy) and math.isfinite(wz)):
            self.get_logger().warning(f"ignoring non-finite /cmd_vel (linear {vx}, {vy}, angular {wz}): robot stops",
                                      throttle_duration_sec=2.0)
            vx = vy = wz = 0.0
        elif math.hypot(vx, vy) > self.cfg.v_pref + 1e-9:
            self.get_logger().debug(f"/cmd_vel speed {math.hypot(vx, vy):.3f} m/s clipped to v_pref")
        self.cmd = np.array([vx, vy])
        self.cmd_wz = wz
        self.cmd_wall = time.monotonic()
        self.got_cmd = True
        self._maybe_step_lockstep()

    def _on_beep(self, msg: Bool) -> None:
        self.beep = bool(msg.data)
        self.beep_left = self.p["substeps"] if msg.data else 0  # realtime: a beep lasts one time_step
        self.got_beep = True
        self._maybe_step_lockstep()

    def _maybe_step_lockstep(self) -> None:
        if self.p["mode"] != "lockstep" or self.obs_ns is None or self.world is None:
            return
        if self.got_cmd and self.got_beep:
            cmd, beep = self.cmd, self.beep
            self.beep = False
            self._step(cmd[0], cmd[1], beep, self.cmd_wz)

    def _peers_ready(self) -> bool:
        return (self.pub_humans.get_subscription_count() > 0 and self.pub_odom.get_subscription_count() > 0
                and self.sub_cmd.get_publisher_count() > 0 and self.sub_beep.get_publisher_count() > 0)

    def _lockstep_tick(self) -> None:
        now = time.monotonic()
        if not self.started:
            if not self._peers_ready():
                self._ready_since = None
                self.get_logger().info("lockstep: waiting for a policy (subscribers of humans and odom, "
                                       "publishers of cmd_vel and beep)", throttle_duration_sec=10.0)
                return
            if self._ready_since is None:
                self._ready_since = now
            if now - self._ready_since < SETTLE_S:
                return
            self.started = True
            self._start_next()
            return
        if self.first_obs_due is not None:
            if now >= self.first_obs_due and self.world is not None:
                self.first_obs_due = None
                self._publish_observation()
            return
        if self.obs_ns is not None and self.world is not None and now - self.obs_wall > self.p["cmd_timeout"]:
            self.timeouts += 1
            missing = " and ".join(t for t, got in (("cmd_vel", self.got_cmd), ("beep", self.got_beep)) if not got)
            self.get_logger().warning(f"lockstep: no {missing} within cmd_timeout={self.p['cmd_timeout']} s "
                                      "for the last observation: stepping with a stop", throttle_duration_sec=2.0)
            self.beep = False
            self._step(0.0, 0.0, False)

    def _realtime_tick(self) -> None:
        if self.world is None:
            return
        age = time.monotonic() - self.cmd_wall
        if age > self.p["cmd_timeout"]:
            if math.isfinite(age):
                self.get_logger().warning(f"no /cmd_vel for {age:.2f} s (cmd_timeout={self.p['cmd_timeout']} s): "
                                          "robot stopped", throttle_duration_sec=5.0)
            vx = vy = wz = 0.0
        else:
            (vx, vy), wz = self.cmd, self.cmd_wz
        beep = self.beep_left > 0
        self.beep_left = max(0, self.beep_left - 1)
        self._step(vx, vy, beep, wz)

    # -- markers -----------------------------------------------------------------------------------
    def _markers(self, header: Header) -> MarkerArray:
        w = self.world
        out = MarkerArray()
        if not self.markers_cleared:
            out.markers.append(Marker(header=header, action=Marker.DELETEALL))
            self.markers_cleared = True

        def disc(ns, mid, x, y, r, color, height=0.5):
            mk = Marker(header=header, ns=ns, id=mid, type=Marker.CYLINDER, action=Marker.ADD, color=color)
            mk.pose.position.x, mk.pose.position.y, mk.pose.position.z = float(x), float(y), height / 2
            mk.pose.orientation.w = 1.0
            mk.scale.x = mk.scale.y = 2.0 * float(r)
            mk.scale.z = height
            return mk

        for i, (x, y, r) in enumerate(zip(w.human_pos[:, 0], w.human_pos[:, 1], w.human_radii)):
            out.markers.append(disc("humans", i, x, y, r, ColorRGBA(r=0.2, g=0.4, b=0.9, a=0.9)))
        rx, ry = w.robot_pos
        out.markers.append(disc("robot", 0, rx, ry, self.cfg.robot_radius, ColorRGBA(r=0.9, g=0.6, b=0.1, a=1.0)))
        gx, gy = w.robot_goal
        out.markers.append(disc("goal", 0, gx, gy, 0.15, ColorRGBA(r=0.1, g=0.8, b=0.2, a=1.0), height=0.05))
        ring = disc("beep", 0, rx, ry, self.cfg.beep_range, ColorRGBA(r=1.0, g=0.1, b=0.1,
                                                                      a=0.35 if w.last_beep else 0.0), height=0.02)
        out.markers.append(ring)
        return out


def main(args: list[str] | None = None) -> int:
    return run_node(NODE_NAME, CrowdSimNode, args)


if __name__ == "__main__":
    sys.exit(main())
