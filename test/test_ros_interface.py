"""The ROS interface of a Jazzy robot (issue 38 item 4): TwistStamped, RViz's goal_pose, the goal tolerance and
goal_status, the robot's profile as parameters, acceleration limits. In-process, private contexts, deadlines."""
from __future__ import annotations

import math

import numpy as np
import pytest
from geometry_msgs.msg import Twist, TwistStamped
from rclpy.parameter import Parameter
from std_msgs.msg import Header, String

from l2b_nav.ros import conversions as conv
from l2b_nav.ros.crowd_sim_node import CMD_QOS, LATCHED_QOS
from l2b_nav.ros.params import ParameterError
from l2b_nav.ros.policy_node import GOAL_POSE_QOS, PolicyNode

from .ros_util import ros_context, spinner, wait_for
from .test_ros_nodes import FakePolicy, StubPlanner, now_ns, policy_setup, sim_node, stopped


def _listener(ctx, ex, name="listener"):
    from rclpy.node import Node

    node = Node(name, context=ctx)
    ex.add_node(node)
    return node


def _status_listener(ctx, ex, name="status_listener"):
    node = _listener(ctx, ex, name)
    seen = []
    node.create_subscription(String, "goal_status", lambda m: seen.append(m.data), LATCHED_QOS)
    return seen


# -- TwistStamped ------------------------------------------------------------------------------------
def test_twist_stamped_carries_the_decision_stamp_and_the_body_frame():
    with ros_context() as (ctx, ex):
        planner = StubPlanner(vx=0.0, vy=1.0)
        node, sim, spin = policy_setup(ctx, ex, planner, cmd_vel_stamped=True, base_frame="base_footprint")
        got = sim.cmds  # FakeSim subscribes the node's type
        wait_for(lambda: node.pub_cmd.get_subscription_count() >= 1, 5, spin, "a TwistStamped subscriber")
        types = dict(node.get_topic_names_and_types())
        assert types["/cmd_vel"] == ["geometry_msgs/msg/TwistStamped"]  # one type on the topic
        t = now_ns(node) - 123_456_789  # an observation stamped in the past: the command carries its stamp
        sim.send_goal(t)
        wait_for(lambda: node.goal is not None, 5, spin, "goal")
        sim.observe(t, yaw=math.pi / 2)
        wait_for(lambda: got, 5, spin, "a TwistStamped command")
        msg = got[0]
        assert conv.to_ns(msg.header.stamp) == t and msg.header.frame_id == "base_footprint"
        assert isinstance(msg, TwistStamped)
        assert (msg.twist.linear.x, msg.twist.linear.y) == pytest.approx((1.0, 0.0), abs=1e-12)  # +y ahead
        res = node.set_parameters([Parameter("cmd_vel_stamped", value=False)])[0]  # the type is set at start
        assert not res.successful and "read-only" in res.reason


def test_twist_stamped_in_the_world_frame_names_the_odometry_frame():
    with ros_context() as (ctx, ex):
        node, sim, spin = policy_setup(ctx, ex, StubPlanner(vx=0.0, vy=1.0), cmd_vel_stamped=True,
                                       cmd_vel_frame="world")
        t = now_ns(node)
        sim.send_goal(t, frame="odom")
        wait_for(lambda: node.goal is not None, 5, spin, "goal")
        sim.observe(t, frame="odom", odom_frame="odom")
        wait_for(lambda: sim.cmds, 5, spin, "a command")
        assert sim.cmds[0].header.frame_id == "odom" and sim.cmds[0].twist.linear.y == 1.0


def test_crowd_sim_accepts_twist_stamped_end_to_end():
    """crowd_sim and the policy both with cmd_vel_stamped: the episode runs as with Twist, one reply per step."""
    with ros_context() as (ctx, ex):
        sim = sim_node(ctx, ex, num_humans=0, episodes=1, cmd_vel_stamped=True)
        pol = PolicyNode(planner=StubPlanner(vx=0.0, vy=1.0), context=ctx, parameter_overrides=[
            Parameter("cmd_vel_stamped", value=True), Parameter("use_sim_time", value=True)])
        ex.add_node(pol)
        fake = FakePolicy(ctx, ex, cmd_type=TwistStamped)  # listens only (never replies)
        spin = spinner(ex)
        wait_for(lambda: fake.episodes, 20, spin, "an episode")
        ep = fake.episodes[0]
        assert ep["result"] == "success" and ep["cmd_timeouts"] == 0 and ep["steps"] == 31  # 7.7 m at 1 m/s
        assert pol.decisions == ep["steps"] and sim.finished == 1


# -- RViz's goal_pose ----------------------------------------------------------------------------------
def test_volatile_goal_pose_starts_an_episode_and_status_is_latched(capfd):
    with ros_context() as (ctx, ex):
        planner = StubPlanner(vx=0.0, vy=1.0)
        node, sim, spin = policy_setup(ctx, ex, planner, cmd_vel_frame="world")
        rviz = _listener(ctx, ex, "rviz")
        pub = rviz.create_publisher(conv.PoseStamped, "goal_pose", GOAL_POSE_QOS)  # as RViz's 2D Goal Pose
        assert pub.qos_profile.durability.name == "VOLATILE"
        wait_for(lambda: pub.get_subscription_count() >= 1, 5, spin, "the policy's goal_pose subscription")
        resets = planner.resets
        stamp = now_ns(node) - 5 * 10**9  # RViz's own clock: the goal still starts on arrival
        pub.publish(conv.goal_to_pose([0.0, 4.0], Header(stamp=conv.to_time(stamp), frame_id="map")))
        wait_for(lambda: node.goal is not None, 5, spin, "the goal from goal_pose")
        assert planner.resets == resets + 1 and node.goal.topic == "goal_pose" and node.goal.stamp > stamp
        t = now_ns(node)
        sim.observe(t)
        wait_for(lambda: sim.cmds, 5, spin, "a decision")
        assert sim.cmds[0].linear.y == 1.0 and planner.calls[0].t == pytest.approx(0.0, abs=0.5)
        late = _status_listener(ctx, ex)  # a late subscriber gets the latched status
        wait_for(lambda: late, 5, spin, "goal_status")
        assert late == ["active"]
    assert "goal (0.00, 4.00) in 'map' from /goal_pose: active" in capfd.readouterr().err


def test_goal_in_another_frame_aborted_with_one_warning_per_frame(capfd):
    with ros_context() as (ctx, ex):
        planner = StubPlanner(vx=0.0, vy=1.0)
        node, sim, spin = policy_setup(ctx, ex, planner, cmd_vel_frame="world")
        rviz = _listener(ctx, ex, "rviz")
        pub = rviz.create_publisher(conv.PoseStamped, "goal_pose", GOAL_POSE_QOS)
        wait_for(lambda: pub.get_subscription_count() >= 1, 5, spin, "goal_pose subscription")
        status = _status_listener(ctx, ex)
        t = now_ns(node)
        sim.observe(t, odom_frame="odom", frame="odom")  # odometry in 'odom', no goal yet
        wait_for(lambda: node.odom is not None, 5, spin, "odometry")
        for k in range(2):  # RViz with fixed frame 'map', twice
            pub.publish(conv.goal_to_pose([0.0, 4.0], Header(frame_id="map")))
            wait_for(lambda k=k: status.count("aborted") == k + 1, 5, spin, "aborted")
        sim.observe(t + 10**6, odom_frame="odom", frame="odom")
        wait_for(lambda: sim.cmds and sim.beeps, 5, spin, "a reply")
        assert all(stopped(c, b) for c, b in zip(sim.cmds, sim.beeps)) and not planner.calls
        pub.publish(conv.goal_to_pose([0.0, 4.0], Header(frame_id="odom")))  # the right frame: driven to
        wait_for(lambda: status[-1:] == ["active"], 5, spin, "active")
        sim.observe(now_ns(node), odom_frame="odom", frame="odom")  # after the goal's arrival
        wait_for(lambda: sim.cmds[-1].linear.y == 1.0, 5, spin, "a decision")
    err = capfd.readouterr().err
    lines = [line for line in err.splitlines() if "frames differ: /goal_pose is in 'map' but /odom in 'odom'" in line]
    assert len(lines) == 1 and "set the fixed frame to 'odom'" in lines[0], err


# -- goal tolerance and goal_status --------------------------------------------------------------------
@pytest.mark.parametrize("trigger", ["stamp", "rate"])
def test_goal_tolerance_stops_the_robot_logs_once_and_latches_reached(trigger, capfd):
    with ros_context() as (ctx, ex):
        planner = StubPlanner(vx=0.0, vy=1.0, beep=True)
        node, sim, spin = policy_setup(ctx, ex, planner, cmd_vel_frame="world", goal_tolerance=0.5, trigger=trigger,
                                       control_rate=20.0)
        sim.send_goal(now_ns(node))  # goal (0, 4)
        wait_for(lambda: node.goal is not None, 5, spin, "goal")
        for y in (3.0, 3.6, 3.6, 3.55):  # 1.0 m away: driving; 0.4 m < 0.5 m: reached, and it stays reached
            n = len(sim.cmds)
            t = now_ns(node)
            sim.send_odom(t, pos=(0.0, y))
            sim.send_humans(t)
            wait_for(lambda n=n: len(sim.cmds) > n and len(sim.beeps) > n, 5, spin, "a reply")
            # a rate tick may still answer the previous odometry: wait for one on this one (a loaded host is slow)
            driving = y == 3.0
            wait_for(lambda d=driving: (sim.cmds[-1].linear.y == 1.0) == d, 5, spin, f"the reply to y={y}")
            n = len(sim.cmds)
            spin(0.1)
            assert all((c.linear.y == 1.0) == driving for c in sim.cmds[n:]), y  # and it stays so
        assert stopped(sim.cmds[-1], sim.beeps[-1]) and node.goal.state == "reached"
        late = _status_listener(ctx, ex)
        wait_for(lambda: late, 5, spin, "goal_status")
        assert late == ["reached"]
        sim.goal.publish(conv.goal_to_pose([0.0, -4.0], Header(stamp=conv.to_time(now_ns(node)), frame_id="map")))
        wait_for(lambda: late[-1] == "active", 5, spin, "a new goal is active")
        t = now_ns(node)
        sim.send_odom(t, pos=(0.0, 3.6))
        sim.send_humans(t)
        wait_for(lambda: sim.cmds[-1].linear.y == 1.0, 5, spin, "driving again")
    err = capfd.readouterr().err
    assert err.count("goal (0.00, 4.00) reached") == 1, err


def test_a_robot_out_of_the_tolerance_again_drives_on(capfd):
    """Reached is not forever: odometry beyond the tolerance again (pushed off, or odometry that ran ahead of the
    robot when it stopped) makes the goal active again and the robot drives on; logged once per goal."""
    with ros_context() as (ctx, ex):
        planner = StubPlanner(vx=0.0, vy=1.0)
        node, sim, spin = policy_setup(ctx, ex, planner, cmd_vel_frame="world", goal_tolerance=0.5)
        sim.send_goal(now_ns(node))  # goal (0, 4)
        wait_for(lambda: node.goal is not None, 5, spin, "goal")
        for y, driving, state in ((3.6, False, "reached"), (3.4, True, "active"), (3.7, False, "reached"),
                                  (3.3, True, "active")):
            n = len(sim.cmds)
            t = now_ns(node)
            sim.send_odom(t, pos=(0.0, y))
            sim.send_humans(t)
            wait_for(lambda n=n: len(sim.cmds) > n, 5, spin, "a reply")
            assert (sim.cmds[-1].linear.y == 1.0) == driving and node.goal.state == state, y
    err = capfd.readouterr().err
    assert err.count("away again, beyond goal_tolerance 0.5 m: driving on") == 1, err


def test_default_tolerance_is_the_robot_radius():
    with ros_context() as (ctx, ex):
        planner = StubPlanner(vx=0.0, vy=1.0)
        node, sim, spin = policy_setup(ctx, ex, planner, cmd_vel_frame="world")
        assert node._tolerance() == 0.3 == node.p["robot_radius"]
        sim.send_goal(now_ns(node))
        wait_for(lambda: node.goal is not None, 5, spin, "goal")
        for y, moving in ((3.65, True), (3.75, False)):
            n, t = len(sim.cmds), now_ns(node) + len(sim.cmds)
            sim.send_odom(t, pos=(0.0, y))
            sim.send_humans(t)
            wait_for(lambda n=n: len(sim.cmds) > n, 5, spin, "a reply")
            assert (sim.cmds[-1].linear.y == 1.0) is moving, y


# -- the robot's profile --------------------------------------------------------------------------------
@pytest.mark.parametrize("params, match", [
    ({"kinematics": "diff_drive"}, "kinematics='diff_drive' is invalid: expected one of 'holonomic', 'unicycle'"),
    ({"accel_max": -1.0}, r"accel_max=-1.0 is out of range: expected .*\[0.0, 100.0\]"),
    ({"omega_max": -2.0}, r"omega_max=-2.0 is out of range"),
    ({"angular_accel_max": -3.0}, r"angular_accel_max=-3.0 is out of range"),
    ({"robot_radius": 0.4}, r"the model \(bundled\) does not cover this robot: robot_radius=0.4 m, but it was "
                            r"trained for 0.3 m; .*; the robot does not move"),
    ({"v_pref": 0.7}, r"v_pref=0.7 m/s, but it was trained for 1 m/s"),
    ({"accel_max": 1.5}, r"accel_max=1.5, but it was trained without that limit"),  # the paper's robot: no limits
    ({"kinematics": "unicycle"}, r"kinematics='unicycle', but it was trained for 'holonomic'"),
    ({"site_memory": True, "kinematics": "unicycle"}, r"site_memory=True is invalid with kinematics='unicycle'"),
])
def test_bad_profile_refused_with_one_line_and_nothing_published(params, match):
    with ros_context() as (ctx, ex):
        probe = _listener(ctx, ex, "probe")
        got = []
        probe.create_subscription(Twist, "cmd_vel", got.append, CMD_QOS)
        with pytest.raises(ParameterError, match=match) as info:
            PolicyNode(planner=StubPlanner(), context=ctx,
                       parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])
        assert "\n" not in str(info.value)
        spinner(ex)(0.2)
        assert not got


def test_profile_parameters_declared_with_ranges_and_paper_defaults():
    with ros_context() as (ctx, ex):
        node = PolicyNode(planner=StubPlanner(), context=ctx)
        ex.add_node(node)
        want = {"kinematics": "holonomic", "robot_radius": 0.3, "v_pref": 1.0, "omega_max": 0.0, "accel_max": 0.0,
                "angular_accel_max": 0.0, "goal_tolerance": 0.0, "cmd_vel_stamped": False, "base_frame": "base_link"}
        for name, value in want.items():
            assert node.get_parameter(name).value == value, name
            d = node.describe_parameter(name)
            assert d.description, name
            if isinstance(value, float):
                assert d.floating_point_range and d.floating_point_range[0].from_value == (
                    0.05 if name in ("robot_radius", "v_pref") else 0.0), name
        assert "holonomic, unicycle" in node.describe_parameter("kinematics").additional_constraints
        res = node.set_parameters([Parameter("accel_max", value=1.0)])[0]
        assert not res.successful and "read-only" in res.reason  # the robot is set at start


def test_a_model_switch_to_a_model_for_another_robot_is_refused(tmp_path):
    from l2b_nav.learn.planner import load_planner
    from l2b_nav.learn.profile import profile_of

    big = load_planner("l2b_sarl", 0.2, num_threads=1)
    big.env_cfg = big.env_cfg.replace(robot_radius=0.45)
    path = big.save(tmp_path / "big.pt", meta={"profile": profile_of(big.env_cfg)})  # as train records it
    with ros_context() as (ctx, ex):
        node = PolicyNode(planner=load_planner("l2b_sarl", 0.2, num_threads=1), context=ctx,
                          parameter_overrides=[Parameter("use_sim_time", value=False)])
        ex.add_node(node)
        cur = node.planner
        res = node.set_parameters([Parameter("model_path", value=str(path))])[0]
        assert not res.successful and node.planner is cur and "\n" not in res.reason
        assert "does not cover this robot: robot_radius=0.3 m, but it was trained for 0.45 m" in res.reason
        with pytest.raises(ParameterError, match="robot_radius=0.3 m, but it was trained for 0.45 m"):
            PolicyNode(context=ctx, parameter_overrides=[Parameter("model_path", value=str(path))])


# -- acceleration limits -----------------------------------------------------------------------------------
def limited_stub(**kw):
    """A stand-in for a model trained with accel_max 1 m/s^2 that ignores it (the node must still hold it)."""
    from l2b_nav.learn.profile import profile_of

    planner = StubPlanner(**kw)
    planner.env_cfg = planner.env_cfg.replace(accel_max=1.0)
    planner.meta = {"policy": "stub", "profile": profile_of(planner.env_cfg)}
    return planner


def test_accel_max_ramps_the_commands_and_a_stop_is_immediate():
    with ros_context() as (ctx, ex):
        planner = limited_stub(vx=0.0, vy=1.0)
        node, sim, spin = policy_setup(ctx, ex, planner, cmd_vel_frame="world", accel_max=1.0)
        assert node.control_rate == 4.0  # 1 / time_step of the model: 0.25 m/s per decision at 1 m/s^2
        t0 = now_ns(node)
        sim.send_goal(t0)
        wait_for(lambda: node.goal is not None, 5, spin, "goal")
        for k in range(6):
            sim.observe(t0 + k * 250_000_000)
            wait_for(lambda k=k: len(sim.cmds) == k + 1, 5, spin, "a reply")
        assert [c.linear.y for c in sim.cmds] == pytest.approx([0.25, 0.5, 0.75, 1.0, 1.0, 1.0])
        planner.fail = True  # a failed decision: the stop is not rate-limited
        sim.observe(t0 + 6 * 250_000_000)
        wait_for(lambda: len(sim.cmds) == 7, 5, spin, "the stop")
        assert sim.cmds[-1].linear.y == 0.0
        planner.fail = False
        sim.observe(t0 + 7 * 250_000_000)  # and the ramp starts again from rest
        wait_for(lambda: len(sim.cmds) == 8, 5, spin, "a reply")
        assert sim.cmds[-1].linear.y == pytest.approx(0.25)
        np.testing.assert_allclose([c.linear.x for c in sim.cmds], 0.0)


def test_crowd_sim_goal_status_and_accel_limits_leave_lockstep_unchanged():
    """The paper robot with crowd_sim: every episode ends in crowd_sim (its success test is the default tolerance)
    before the node would see the goal reached, so goal_status is active for each episode's goal."""
    with ros_context() as (ctx, ex):
        sim_node(ctx, ex, num_humans=0, episodes=2)
        pol = PolicyNode(planner=StubPlanner(vx=0.0, vy=1.0), context=ctx,
                         parameter_overrides=[Parameter("use_sim_time", value=True)])
        ex.add_node(pol)
        fake = FakePolicy(ctx, ex)
        status = _status_listener(ctx, ex)
        spin = spinner(ex)
        wait_for(lambda: len(fake.episodes) == 2, 30, spin, "two episodes")
        assert [e["result"] for e in fake.episodes] == ["success", "success"]
        assert [e["steps"] for e in fake.episodes] == [31, 31] and pol.decisions == 62 and pol.stops <= 1
        wait_for(lambda: len(status) >= 2, 5, spin, "statuses")
        assert set(status) == {"active"}


def test_a_reached_goal_silences_the_beep_too():
    with ros_context() as (ctx, ex):
        planner = StubPlanner(beep=True)
        node, sim, spin = policy_setup(ctx, ex, planner, goal_tolerance=9.0)  # (0, -4) is 8 m from the goal
        sim.send_goal(now_ns(node))
        wait_for(lambda: node.goal is not None, 5, spin, "goal")
        sim.observe(now_ns(node))
        wait_for(lambda: sim.beeps, 5, spin, "a reply")
        assert sim.beeps == [False] and stopped(sim.cmds[0], False) and not planner.calls


# -- differential drive (kinematics unicycle) ----------------------------------------------------------------
class UnicycleStub(StubPlanner):
    """A unicycle model's stand-in: a fixed (v, omega) command (learn.planner.Decision), recording the turn rate it
    was given; its profile: a unicycle at 0.3 m, 1 m/s, omega_max 2 rad/s, angular_accel_max 4 rad/s^2."""

    def __init__(self, v=1.0, omega=0.0, **kw):
        from l2b_nav.learn.profile import profile_of
        from l2b_nav.sim.config import EnvConfig

        super().__init__(**kw)
        self.env_cfg = EnvConfig(kinematics="unicycle", omega_max=2.0, angular_accel_max=4.0)
        self.meta = {"policy": "stub", "profile": profile_of(self.env_cfg)}
        self.v, self.omega, self.omegas = v, omega, []

    def decide(self, robot, humans, t, ids=None, observe=True, record=True, omega=0.0):
        from l2b_nav.learn.planner import Decision

        if record:
            self._answer(robot, humans, t, ids)
            self.omegas.append(omega)
        heading = float(robot[8])
        return Decision(self.v * math.cos(heading), self.v * math.sin(heading), self.beep, 0, self.v, self.omega)


def test_unicycle_heading_in_and_linear_x_angular_z_out():
    with ros_context() as (ctx, ex):
        planner = UnicycleStub(v=0.8, omega=3.0)  # turns faster than the robot's omega_max
        node, sim, spin = policy_setup(ctx, ex, planner, kinematics="unicycle", omega_max=2.5,
                                       angular_accel_max=4.0)
        planner.omegas.clear()  # the warm-up's
        t0 = now_ns(node)
        sim.send_goal(t0)
        wait_for(lambda: node.goal is not None, 5, spin, "goal")
        for k, yaw in enumerate((0.4, 0.9, 1.3)):
            odom = conv.robot_to_odom([0.0, -4.0], [0.0, 0.0], Header(stamp=conv.to_time(t0 + k * 250_000_000),
                                                                      frame_id="map"), yaw, omega=0.5 * k)
            sim.send_odom(0, msg=odom)
            sim.send_humans(t0 + k * 250_000_000)
            wait_for(lambda k=k: len(sim.cmds) == k + 1, 5, spin, "a reply")
        assert [c.robot[8] for c in planner.calls] == pytest.approx([0.4, 0.9, 1.3])  # the odometry yaw: heading
        assert planner.omegas == [0.0, 0.5, 1.0]  # its angular.z reaches the planner's acceleration limit
        assert [c.linear.x for c in sim.cmds] == pytest.approx([0.8] * 3)
        # omega: 3.0 clipped to omega_max 2.5, and from rest by at most 4 rad/s^2 * 0.25 s = 1 rad/s per decision
        assert [c.angular.z for c in sim.cmds] == pytest.approx([1.0, 2.0, 2.5])
        planner.fail = True
        sim.observe(t0 + 3 * 250_000_000)
        wait_for(lambda: len(sim.cmds) == 4, 5, spin, "a stop")
        assert all(c.linear.y == 0.0 for c in sim.cmds) and stopped(sim.cmds[-1], False)


def test_crowd_sim_drives_the_differential_drive_from_linear_x_and_angular_z():
    """crowd_sim's unicycle world with the node's unicycle path: a robot that turns at first, its heading in /odom
    fed back, reaches the goal; linear.y is 0 in every command."""
    with ros_context() as (ctx, ex):
        sim_node(ctx, ex, num_humans=0, episodes=1, kinematics="unicycle", omega_max=2.0)

        class Steer(UnicycleStub):  # steer towards the goal: omega proportional to the heading error
            def decide(self, robot, humans, t, ids=None, observe=True, record=True, omega=0.0):
                err = math.remainder(math.atan2(robot[6] - robot[1], robot[5] - robot[0]) - robot[8], math.tau)
                self.omega = max(-2.0, min(2.0, 4.0 * err)) + (1.0 if t < 0.5 else 0.0)  # a detour at first
                return super().decide(robot, humans, t, ids, observe, record, omega)

        planner = Steer(v=1.0)
        planner.env_cfg = planner.env_cfg.replace(angular_accel_max=0.0)
        from l2b_nav.learn.profile import profile_of
        planner.meta["profile"] = profile_of(planner.env_cfg)
        pol = PolicyNode(planner=planner, context=ctx, parameter_overrides=[
            Parameter("kinematics", value="unicycle"), Parameter("use_sim_time", value=True)])
        ex.add_node(pol)
        fake = FakePolicy(ctx, ex)
        cmds = []
        fake.node.create_subscription(Twist, "cmd_vel", cmds.append, CMD_QOS)
        spin = spinner(ex)
        wait_for(lambda: fake.episodes, 30, spin, "an episode")
        ep = fake.episodes[0]
        assert ep["result"] == "success" and ep["cmd_timeouts"] == 0, ep
        assert cmds and all(c.linear.y == 0.0 for c in cmds)
        assert any(abs(c.angular.z) > 0.5 for c in cmds)
        yaws = [2 * math.atan2(m.pose.pose.orientation.z, m.pose.pose.orientation.w) for m in fake.odom]
        assert max(yaws) - min(yaws) > 0.2  # the heading turned (0.25 rad, then back), and /odom says so
        decided = planner.calls[-pol.decisions:]  # after the warm-up's: one decision per observation
        assert len(decided) == len(yaws) and [c.robot[8] for c in decided] == pytest.approx(yaws)


def test_odometry_from_before_the_goal_cannot_reach_it():
    """A simulator's robot jumps back to its start at a new episode, and the last odometry of the old one, still
    fresh, lies at the new goal: only odometry stamped from the goal's start on can tell it reached."""
    with ros_context() as (ctx, ex):
        planner = StubPlanner(vx=0.0, vy=1.0)
        node, sim, spin = policy_setup(ctx, ex, planner, cmd_vel_frame="world", trigger="rate", control_rate=20.0,
                                       observation_timeout=1.0)
        t_goal = now_ns(node)
        sim.send_goal(t_goal)
        wait_for(lambda: node.goal is not None, 5, spin, "goal")
        sim.send_odom(t_goal - 300_000_000, pos=(0.0, 3.9))  # before the goal, at it
        sim.send_humans(now_ns(node))
        wait_for(lambda: any(c.linear.y == 1.0 for c in sim.cmds), 5, spin, "a decision that drives")
        assert node.goal.state == "active"
        sim.send_odom(now_ns(node), pos=(0.0, 3.9))  # after the goal's start: reached
        wait_for(lambda: node.goal.state == "reached", 5, spin, "reached")
        n = len(sim.cmds)
        wait_for(lambda: len(sim.cmds) > n, 5, spin, "a stop")
        assert stopped(sim.cmds[-1], sim.beeps[-1])
