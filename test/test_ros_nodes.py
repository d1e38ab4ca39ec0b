"""In-process tests of the crowd_sim and policy nodes (private contexts, deadlines instead of sleeps)."""
from __future__ import annotations

import json
import math
import time
from types import SimpleNamespace

import numpy as np
import pytest
import yaml
from geometry_msgs.msg import Twist  # no importorskip: without rclpy these tests fail
from rclpy.parameter import Parameter
from std_msgs.msg import Bool, Header, String
from std_srvs.srv import Trigger

from l2b_nav.ros import conversions as conv
from l2b_nav.ros.crowd_sim_node import CMD_QOS, EPISODE_QOS, LATCHED_QOS, OBS_QOS, CrowdSimNode
from l2b_nav.ros.params import ENV_SPECS, ParameterError
from l2b_nav.ros.policy_node import PolicyNode
from l2b_nav.sense.tracking import prediction_margin
from l2b_nav.sim.config import EnvConfig

from .ros_util import REPO, ros_context, spinner, wait_for


class StubPlanner:
    """Planner stand-in with the planner's ``decide`` signature: a fixed decision (or a failure), recording what it
    was asked and when. A call with ``record=False`` (the node's prewarm) leaves it as it was, as the planner's
    contract says: it is answered, not recorded."""

    def __init__(self, vx=0.0, vy=1.0, beep=False, fail=False):
        self.env_cfg, self.meta, self.actions = EnvConfig(), {"policy": "stub"}, list(range(17))
        self.vx, self.vy, self.beep, self.fail = vx, vy, beep, fail
        self.calls = []
        self.resets = 0
        self.compliance_prior = 1.0

    def decide(self, robot, humans, t, ids=None, observe=True, record=True):
        if not record:
            return SimpleNamespace(vx=self.vx, vy=self.vy, beep=self.beep, action=0)
        return self._answer(robot, humans, t, ids)

    def _answer(self, robot, humans, t, ids):
        self.calls.append(SimpleNamespace(robot=np.array(robot), humans=np.array(humans), t=t,
                                          ids=None if ids is None else np.array(ids), wall_ns=time.time_ns()))
        if self.fail:
            raise RuntimeError("boom")
        return SimpleNamespace(vx=self.vx, vy=self.vy, beep=self.beep, action=0)

    def reset(self):
        self.resets += 1


class FakePolicy:
    """A test node on the policy side of crowd_sim: records observations, replies on demand."""

    def __init__(self, ctx, ex, auto_reply=None, cmd_type=Twist):
        from rclpy.node import Node

        self.node = Node("fake_policy", context=ctx)
        self.cmd = self.node.create_publisher(cmd_type, "cmd_vel", CMD_QOS)  # one type per topic in a process
        self.beep = self.node.create_publisher(Bool, "beep", CMD_QOS)
        self.odom, self.humans, self.episodes, self.goals = [], [], [], []
        self.auto_reply = auto_reply
        self.node.create_subscription(conv.Odometry, "odom", self.odom.append, OBS_QOS)
        self.node.create_subscription(conv.PointCloud2, "humans", self._on_humans, OBS_QOS)
        self.node.create_subscription(String, "crowd_sim/episode", lambda m: self.episodes.append(json.loads(m.data)),
                                      EPISODE_QOS)
        self.node.create_subscription(conv.PoseStamped, "goal", self.goals.append, LATCHED_QOS)
        ex.add_node(self.node)

    def _on_humans(self, msg):
        self.humans.append(msg)
        if self.auto_reply is not None:
            self.reply(*self.auto_reply)

    def reply(self, vx, vy, beep=False):
        t = Twist()
        t.linear.x, t.linear.y = vx, vy
        self.cmd.publish(t)
        self.beep.publish(Bool(data=beep))


def sim_node(ctx, ex, **params):
    node = CrowdSimNode(context=ctx, parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])
    ex.add_node(node)
    return node


# -- parameters ------------------------------------------------------------------------------------
def test_every_env_parameter_declared_with_description_and_range():
    with ros_context() as (ctx, ex):
        sim = sim_node(ctx, ex)
        cfg = EnvConfig.from_yaml(REPO / "config" / "env.yaml")
        for name, value in cfg.to_dict().items():
            assert sim.get_parameter(name).value == value, name
            d = sim.describe_parameter(name)
            assert d.description, name
            if ENV_SPECS[name].type in (int, float):
                assert d.integer_range or d.floating_point_range, name
        for name in ("mode", "real_time_factor", "episodes", "first_case", "cmd_timeout"):
            assert sim.describe_parameter(name).description
        assert sim.cfg == cfg


def test_params_file_matches_env_yaml():
    env = yaml.safe_load((REPO / "config" / "env.yaml").read_text())
    sim = yaml.safe_load((REPO / "config" / "crowd_sim.yaml").read_text())["crowd_sim"]["ros__parameters"]
    assert {k: sim[k] for k in env} == env
    for k, v in env.items():  # typed exactly as ROS will read it (1.0 is a double, 1 an integer)
        assert type(sim[k]) is type(v), k


def test_packaged_params_files_match_the_builtin_defaults():
    """A node run from an install without config/ gets the same defaults as with it (e.g. the policy node's
    freezing-robot guard, stall_window 2.0 = learn.progress.DEPLOYED_WINDOW)."""
    from l2b_nav.learn.progress import DEPLOYED_TIEBREAK, DEPLOYED_WINDOW
    from l2b_nav.ros.params import BUILTIN_POLICY_DEFAULTS, BUILTIN_SIM_DEFAULTS

    for name, builtin in (("crowd_sim", BUILTIN_SIM_DEFAULTS), ("policy", BUILTIN_POLICY_DEFAULTS)):
        packaged = yaml.safe_load((REPO / "config" / f"{name}.yaml").read_text())[name]["ros__parameters"]
        for key, value in builtin.items():
            assert packaged[key] == value and type(packaged[key]) is type(value), (name, key, packaged.get(key))
    assert BUILTIN_POLICY_DEFAULTS["stall_window"] == DEPLOYED_WINDOW == 2.0
    assert BUILTIN_POLICY_DEFAULTS["goal_tiebreak"] == DEPLOYED_TIEBREAK == 0.01


def test_params_file_works_as_ros_params_file(tmp_path):
    data = yaml.safe_load((REPO / "config" / "crowd_sim.yaml").read_text())
    data["crowd_sim"]["ros__parameters"].update(num_humans=7, reaction="gaussian", cmd_timeout=3.5)
    path = tmp_path / "p.yaml"
    path.write_text(yaml.safe_dump(data))
    with ros_context() as (ctx, ex):
        node = CrowdSimNode(context=ctx, cli_args=["--ros-args", "--params-file", str(path)])
        ex.add_node(node)
        assert (node.cfg.num_humans, node.cfg.reaction, node.p["cmd_timeout"]) == (7, "gaussian", 3.5)
        policy = PolicyNode(planner=StubPlanner(), context=ctx,
                            cli_args=["--ros-args", "--params-file", str(REPO / "config" / "policy.yaml")])
        ex.add_node(policy)
        assert policy.get_parameter("use_sim_time").value is True and policy.p["beta"] == 0.2


@pytest.mark.parametrize("params, match", [
    ({"num_humans": 100}, "num_humans"),
    ({"time_step": 1}, "time_step=1 has the wrong type"),
    ({"mode": "fast"}, "mode='fast'.*lockstep"),
    ({"reaction": "panic"}, "reaction"),
    ({"time_step": 0.5, "time_limit": 0.25}, "time_step=0.5 must not exceed"),
])
def test_bad_crowd_sim_parameters_rejected_clearly(params, match):
    with ros_context() as (ctx, _):
        with pytest.raises(ParameterError, match=match) as info:
            CrowdSimNode(context=ctx, parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])
        assert "\n" not in str(info.value)


def test_policy_beta_integer_and_range_rejected_clearly():
    with ros_context() as (ctx, _):
        with pytest.raises(ParameterError, match=r"beta=1 has the wrong type.*floating-point.*\[0.1, 0.4\]"):
            PolicyNode(planner=StubPlanner(), context=ctx, parameter_overrides=[Parameter("beta", value=1)])
        with pytest.raises(ParameterError, match=r"beta=0.9 is out of range: expected .*\[0.1, 0.4\]"):
            PolicyNode(planner=StubPlanner(), context=ctx, parameter_overrides=[Parameter("beta", value=0.9)])


def test_runtime_parameter_changes_validated():
    with ros_context() as (ctx, ex):
        sim = sim_node(ctx, ex)
        bad = sim.set_parameters([Parameter("num_humans", value=99)])[0]
        assert not bad.successful
        assert not sim.set_parameters([Parameter("v_pref", value=2)])[0].successful  # integer for a double
        assert not sim.set_parameters([Parameter("mode", value="realtime")])[0].successful  # read-only
        assert sim.set_parameters([Parameter("num_humans", value=3)])[0].successful
        assert sim.cfg.num_humans == 3


# -- crowd_sim -------------------------------------------------------------------------------------
def test_lockstep_observations_goal_episode_and_reset():
    with ros_context() as (ctx, ex):
        sim = sim_node(ctx, ex, num_humans=4, episodes=2, first_case=7)
        fake = FakePolicy(ctx, ex, auto_reply=(0.0, 1.0, False))
        spin = spinner(ex)
        wait_for(lambda: len(fake.episodes) >= 2, 20, spin, "two episodes")
        ep = fake.episodes[0]
        assert {"episode", "case", "result", "time", "beeps", "min_separation", "path_length"} <= set(ep)
        assert ep["case"] == 7 and fake.episodes[1]["case"] == 8
        assert ep["result"] in ("success", "collision", "timeout")
        # /odom and /humans of one step carry the same stamp, one pair per step
        wait_for(lambda: len(fake.odom) == len(fake.humans), 5, spin, "matching odom/humans")
        assert [conv.to_ns(m.header.stamp) for m in fake.odom] == [conv.to_ns(m.header.stamp) for m in fake.humans]
        stamps = [conv.to_ns(m.header.stamp) for m in fake.odom]
        assert stamps == sorted(set(stamps))
        assert len(fake.odom) == sum(e["steps"] for e in fake.episodes)
        # the goal is latched: a late subscriber still gets it
        from rclpy.node import Node
        late = Node("late", context=ctx)
        goals = []
        late.create_subscription(conv.PoseStamped, "goal", goals.append, LATCHED_QOS)
        ex.add_node(late)
        wait_for(lambda: goals, 5, spin, "latched goal")
        assert goals[0].pose.position.y == pytest.approx(4.0)
        # reset starts the next case
        cli = late.create_client(Trigger, "crowd_sim/reset")
        wait_for(cli.service_is_ready, 5, spin, "reset service")
        fut = cli.call_async(Trigger.Request())
        wait_for(fut.done, 5, spin, "reset reply")
        assert fut.result().success and "case 9" in fut.result().message
        assert sim.case == 9


def test_nan_cmd_ignored_robot_stops_and_fast_cmd_clipped():
    with ros_context() as (ctx, ex):
        sim = sim_node(ctx, ex, num_humans=0)
        fake = FakePolicy(ctx, ex)
        spin = spinner(ex)
        wait_for(lambda: len(fake.odom) >= 1, 10, spin, "first observation")
        fake.reply(0.0, 5.0)  # 5 m/s -> clipped to v_pref = 1
        wait_for(lambda: len(fake.odom) >= 2, 5, spin, "second observation")
        v = fake.odom[-1].twist.twist.linear
        assert math.hypot(v.x, v.y) == pytest.approx(sim.cfg.v_pref)
        fake.reply(math.nan, 1.0)
        wait_for(lambda: len(fake.odom) >= 3, 5, spin, "third observation")
        v = fake.odom[-1].twist.twist.linear
        assert (v.x, v.y) == (0.0, 0.0)
        fake.reply(math.inf, 0.0)
        wait_for(lambda: len(fake.odom) >= 4, 5, spin, "fourth observation")
        assert fake.odom[-1].twist.twist.linear.y == 0.0
        fake.reply(0.0, 1.0)  # still running
        wait_for(lambda: len(fake.odom) >= 5, 5, spin, "fifth observation")
        assert fake.odom[-1].twist.twist.linear.y == pytest.approx(1.0)


def test_markers_published_while_subscribed():
    from visualization_msgs.msg import MarkerArray

    from l2b_nav.ros.crowd_sim_node import MARKER_QOS

    with ros_context() as (ctx, ex):
        sim_node(ctx, ex, num_humans=3)
        fake = FakePolicy(ctx, ex, auto_reply=(0.0, 1.0, True))
        arrays = []
        fake.node.create_subscription(MarkerArray, "crowd_sim/markers", arrays.append, MARKER_QOS)
        wait_for(lambda: len(arrays) >= 3, 20, spinner(ex), "marker arrays")
        ns = [m.ns for m in arrays[-1].markers]
        assert ns.count("humans") == 3 and {"robot", "goal", "beep"} <= set(ns)


def test_lockstep_timeout_steps_with_a_stop():
    with ros_context() as (ctx, ex):
        sim = sim_node(ctx, ex, num_humans=2, cmd_timeout=0.2)
        fake = FakePolicy(ctx, ex)
        spin = spinner(ex)
        wait_for(lambda: len(fake.odom) >= 2, 10, spin, "a step without any command")
        assert fake.odom[-1].twist.twist.linear.y == 0.0
        assert sim.timeouts >= 1


def test_realtime_mode_steps_on_a_timer():
    with ros_context() as (ctx, ex):
        sim = sim_node(ctx, ex, num_humans=2, mode="realtime", real_time_factor=20.0, cmd_timeout=0.5)
        fake = FakePolicy(ctx, ex)
        spin = spinner(ex)
        wait_for(lambda: len(fake.odom) >= 5, 10, spin, "timer steps")
        fake.reply(0.0, 1.0)
        n0 = len(fake.odom)
        wait_for(lambda: len(fake.odom) > n0 + 1, 5, spin, "steps with the command")
        assert any(m.twist.twist.linear.y == pytest.approx(1.0) for m in fake.odom[n0:])
        assert all(m.twist.twist.linear.y == 0.0 for m in fake.odom[:5])  # no command yet: standing
        # the command goes stale after cmd_timeout (wall): the robot stops again
        n1 = len(fake.odom)
        wait_for(lambda: len(fake.odom) > n1 and fake.odom[-1].twist.twist.linear.y == 0.0, 5, spin, "a stop")
        assert sim.world is not None


def test_realtime_substeps_move_the_world_in_finer_steps_and_a_beep_lasts_time_step():
    with ros_context() as (ctx, ex):
        sim = sim_node(ctx, ex, num_humans=2, mode="realtime", real_time_factor=10.0, substeps=5, cmd_timeout=5.0)
        fake = FakePolicy(ctx, ex)
        spin = spinner(ex)
        wait_for(lambda: len(fake.odom) >= 3, 10, spin, "timer steps")
        stamps = [conv.to_ns(m.header.stamp) for m in fake.odom[-3:]]
        assert np.diff(stamps).tolist() == [50_000_000, 50_000_000]  # time_step 0.25 / 5
        beeps0 = sim.world.metrics.beeps
        fake.reply(0.0, 1.0, beep=True)  # one beep message
        n0 = len(fake.odom)
        wait_for(lambda: len(fake.odom) >= n0 + 8, 10, spin, "more steps")
        assert sim.world.metrics.beeps - beeps0 == 5  # it lasted one time_step: 5 substeps


# -- policy ----------------------------------------------------------------------------------------
class FakeSim:
    """A test node on the crowd_sim side of the policy: publishes observations, records replies."""

    def __init__(self, ctx, ex, cmd_type=Twist):
        from rclpy.node import Node

        self.node = Node("fake_sim", context=ctx)
        self.humans = self.node.create_publisher(conv.PointCloud2, "humans", OBS_QOS)
        self.odom = self.node.create_publisher(conv.Odometry, "odom", OBS_QOS)
        self.goal = self.node.create_publisher(conv.PoseStamped, "goal", LATCHED_QOS)
        self.cmds, self.beeps = [], []
        self.node.create_subscription(cmd_type, "cmd_vel", self.cmds.append, CMD_QOS)
        self.node.create_subscription(Bool, "beep", lambda m: self.beeps.append(m.data), CMD_QOS)
        ex.add_node(self.node)

    def ready(self):
        return (self.humans.get_subscription_count() and self.odom.get_subscription_count()
                and self.goal.get_subscription_count())

    def send_odom(self, stamp_ns, frame="map", yaw=0.0, pos=(0.0, -4.0), vel=(0.0, 0.0), msg=None):
        h = Header(stamp=conv.to_time(stamp_ns), frame_id=frame)
        self.odom.publish(msg if msg is not None else conv.robot_to_odom(pos, vel, h, yaw))

    def send_humans(self, stamp_ns, humans=None, frame="map", cloud=None):
        h = Header(stamp=conv.to_time(stamp_ns), frame_id=frame)
        self.humans.publish(cloud if cloud is not None else
                            conv.humans_to_cloud(np.array([[1.0, 0.0, 0.0, 0.0, 0.3]]) if humans is None else
                                                 humans, h))

    def observe(self, stamp_ns, humans=None, cloud=None, frame="map", odom_frame="map", yaw=0.0):
        self.send_odom(stamp_ns, odom_frame, yaw)
        self.send_humans(stamp_ns, humans, frame, cloud)

    def send_goal(self, stamp_ns=0, frame="map"):
        self.goal.publish(conv.goal_to_pose([0.0, 4.0], Header(stamp=conv.to_time(stamp_ns), frame_id=frame)))


def policy_setup(ctx, ex, planner, **params):
    """A policy node (stamp trigger and wall time unless given) and a FakeSim talking to it (its /cmd_vel of the
    node's type)."""
    params.setdefault("use_sim_time", False)
    params.setdefault("trigger", "stamp")
    params = {k: v for k, v in params.items() if v is not None}  # None: leave the parameter unset
    node = PolicyNode(planner=planner, context=ctx,
                      parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])
    ex.add_node(node)
    planner.calls.clear()  # drop the warm-up decisions
    sim = FakeSim(ctx, ex, node.cmd_type)
    spin = spinner(ex)
    wait_for(sim.ready, 10, spin, "policy subscriptions")
    return node, sim, spin


def now_ns(node):
    return node.get_clock().now().nanoseconds


def stopped(cmd, beep):
    return (cmd.linear.x, cmd.linear.y, cmd.angular.z) == (0.0, 0.0, 0.0) and beep is False


def test_policy_publishers_exist_before_any_observation():
    with ros_context() as (ctx, ex):
        from rclpy.node import Node

        probe = Node("probe", context=ctx)
        ex.add_node(probe)
        ex.add_node(PolicyNode(planner=StubPlanner(), context=ctx))
        wait_for(lambda: probe.count_publishers("/cmd_vel") and probe.count_publishers("/beep"), 10, spinner(ex),
                 "cmd_vel and beep publishers")
        types = dict(probe.get_topic_names_and_types())
        assert types["/beep"] == ["std_msgs/msg/Bool"] and types["/cmd_vel"] == ["geometry_msgs/msg/Twist"]


def test_missing_or_corrupt_model_names_path_and_train_command(tmp_path):
    from l2b_nav.learn.planner import ModelError

    bad = tmp_path / "corrupt.pt"
    bad.write_bytes(b"not a model")
    with ros_context() as (ctx, _):
        for path in (tmp_path / "missing.pt", bad):
            with pytest.raises(ModelError, match="l2b_nav train") as info:
                PolicyNode(context=ctx, parameter_overrides=[Parameter("model_path", value=str(path))])
            assert str(path) in str(info.value) and "\n" not in str(info.value)


def test_one_reply_per_stamp_with_goal_time_ids_and_beep():
    with ros_context() as (ctx, ex):
        planner = StubPlanner(vx=0.5, vy=0.5, beep=True)
        node, sim, spin = policy_setup(ctx, ex, planner, cmd_vel_frame="world")
        t0 = now_ns(node)
        sim.send_goal(t0)
        wait_for(lambda: node.goal is not None, 5, spin, "goal")
        resets = planner.resets
        for k in range(3):
            sim.observe(t0 + k * 250_000_000)
            wait_for(lambda k=k: len(sim.cmds) == k + 1 and len(sim.beeps) == k + 1, 5, spin, "one reply")
        spin(0.1)
        assert len(sim.cmds) == 3 and sim.beeps == [True, True, True]
        assert (sim.cmds[0].linear.x, sim.cmds[0].linear.y) == (0.5, 0.5)
        assert [c.t for c in planner.calls] == pytest.approx([0.0, 0.25, 0.5])
        assert planner.calls[0].robot.tolist() == [0.0, -4.0, 0.0, 0.0, 0.3, 0.0, 4.0, 1.0, 0.0, 1.0]
        assert planner.calls[0].ids.tolist() == [0]  # the cloud's id field reaches the planner
        sim.observe(t0)  # an old stamp again: no second reply
        spin(0.2)
        assert len(sim.cmds) == 3
        assert planner.resets == resets  # one episode: no reset
        sim.send_goal(t0 + 10**9)  # a new goal: a new episode for the planner
        wait_for(lambda: planner.resets == resets + 1, 5, spin, "planner reset on a new goal")


@pytest.mark.parametrize("yaw", [math.pi / 2, -0.7])
def test_cmd_vel_is_body_frame_by_default(yaw):
    with ros_context() as (ctx, ex):
        planner = StubPlanner(vx=0.0, vy=1.0)  # world frame: +y
        node, sim, spin = policy_setup(ctx, ex, planner)
        t = now_ns(node)
        sim.send_goal(t)
        wait_for(lambda: node.goal is not None, 5, spin, "goal")
        sim.observe(t, yaw=yaw)
        wait_for(lambda: sim.cmds, 5, spin, "a reply")
        c = sim.cmds[0]
        # REP 103: the world velocity (0, 1) seen from a robot facing yaw
        assert (c.linear.x, c.linear.y) == pytest.approx((math.sin(yaw), math.cos(yaw)), abs=1e-12)


def test_policy_starts_over_when_stamps_jump_back():
    with ros_context() as (ctx, ex):
        planner = StubPlanner()
        node, sim, spin = policy_setup(ctx, ex, planner, use_sim_time=True)  # no /clock: ROS time stands at 0
        t = 100 * 10**9
        sim.send_goal(t)
        wait_for(lambda: node.goal is not None, 5, spin, "goal")
        sim.observe(t + 250_000_000)
        wait_for(lambda: len(sim.cmds) == 1 and len(sim.beeps) == 1, 5, spin, "first reply")
        assert sim.cmds[0].linear.y == 1.0
        resets = planner.resets
        sim.send_goal(0)  # a new simulation: stamps from 0 again
        wait_for(lambda: node.goal.stamp == 0, 5, spin, "new goal")
        sim.observe(0)
        wait_for(lambda: len(sim.cmds) == 2 and len(sim.beeps) == 2, 5, spin, "reply after the restart")
        assert sim.cmds[1].linear.y == 1.0 and planner.resets > resets


@pytest.mark.parametrize("case", ["no_goal", "bad_cloud", "missing_field", "wrong_datatype", "nan_cloud", "stale",
                                  "decision_fails", "nan_odom", "older_than_goal", "humans_frame", "goal_frame",
                                  "no_velocities_no_ids_first"])
def test_policy_safety_stops(case, capfd):
    with ros_context() as (ctx, ex):
        planner = StubPlanner(vx=0.0, vy=1.0, beep=True, fail=case == "decision_fails")
        node, sim, spin = policy_setup(ctx, ex, planner, observation_timeout=0.5, cmd_vel_frame="world")
        t = now_ns(node)
        if case != "no_goal":
            sim.send_goal(t - 10**9 if case == "stale" else t + 10**8 if case == "older_than_goal" else t,
                          frame="odom" if case == "goal_frame" else "map")
            wait_for(lambda: node.goal is not None, 5, spin, "goal")
        cloud = None
        hdr = Header(stamp=conv.to_time(t), frame_id="map")
        if case == "bad_cloud":
            cloud = conv.humans_to_cloud(np.zeros((2, 5)) + 0.3, hdr)
            cloud.point_step = 27
        elif case == "missing_field":
            cloud = conv.humans_to_cloud(np.zeros((2, 5)) + 0.3, hdr)
            cloud.fields = [f for f in cloud.fields if f.name != "y"]
        elif case == "wrong_datatype":
            cloud = conv.humans_to_cloud(np.zeros((2, 5)) + 0.3, hdr)
            cloud.fields[0].datatype = 8  # FLOAT64
        elif case == "nan_cloud":
            cloud = conv.humans_to_cloud(np.array([[1.0, math.nan, 0.0, 0.0, 0.3]]), hdr)
        if case == "nan_odom":
            odom = conv.robot_to_odom([0.0, -4.0], [0.0, 0.0], hdr)
            odom.twist.twist.linear.x = math.nan
            sim.send_odom(t, msg=odom)
            sim.send_humans(t)
        elif case == "no_velocities_no_ids_first":
            sim.send_odom(t)  # stamp trigger, a detector cloud: decided with velocities 0 (first sight)
            sim.humans.publish(conv.detections_to_cloud([[1.0, 0.0]], hdr))
        else:
            sim.observe(t - 10**9 if case == "stale" else t, cloud=cloud,
                        frame="laser" if case == "humans_frame" else "map")
        wait_for(lambda: sim.cmds and sim.beeps, 5, spin, "a reply")
        c = sim.cmds[0]
        if case == "no_velocities_no_ids_first":
            # accepted, not a stop: a first sight has velocity 0 and the default radius
            assert c.linear.y == 1.0 and planner.calls[0].humans.tolist() == [[1.0, 0.0, 0.0, 0.0, 0.3]]
        else:
            assert stopped(c, sim.beeps[0]), case
        # still alive: a good observation afterwards is decided normally
        if case not in ("no_goal", "decision_fails", "older_than_goal", "goal_frame"):
            t2 = now_ns(node)
            sim.observe(t2)
            wait_for(lambda: len(sim.cmds) >= 2 and len(sim.beeps) >= 2, 5, spin, "a decision")
            assert sim.cmds[-1].linear.y == 1.0 and sim.beeps[-1] is True
    err = capfd.readouterr().err
    assert "Traceback" not in err
    expected = {"no_goal": "no goal received", "bad_cloud": "does not fit in point_step=27",
                "missing_field": "missing field(s) ['y']",
                "wrong_datatype": "'x' is FLOAT64", "nan_cloud": "NaN or infinite", "stale": "stale observation",
                "decision_fails": "decision failed (RuntimeError: boom)", "nan_odom": "/odom: NaN",
                "older_than_goal": "older than the current goal",
                "humans_frame": "frames differ: /humans is in 'laser' but /odom in 'map'",
                "goal_frame": "frames differ: /goal is in 'odom' but /odom in 'map'",
                "no_velocities_no_ids_first": "velocities estimated from consecutive clouds by nearest neighbour"}
    lines = [line for line in err.splitlines() if expected[case] in line]
    assert len(lines) == 1, err  # one line (throttled), naming the reason


# -- rate trigger (a robot's asynchronous sensors) --------------------------------------------------
def test_rate_trigger_latest_inputs_predicted_forward_body_frame():
    with ros_context() as (ctx, ex):
        planner = StubPlanner(vx=0.0, vy=1.0)
        node, sim, spin = policy_setup(ctx, ex, planner, trigger="auto", control_rate=20.0)  # wall time: rate
        sim.send_goal(0)  # unstamped (ros2 topic pub): the episode starts when it arrives
        wait_for(lambda: node.goal is not None, 5, spin, "goal")
        goal_arrival = time.time_ns()
        t_h = time.time_ns() - 50_000_000  # a cloud 50 ms old, one pedestrian walking at (1, 0.5) m/s
        sim.humans.publish(conv.detections_to_cloud(  # a tracker's cloud with velocities but no id field
            [[1.0, 2.0]], Header(stamp=conv.to_time(t_h), frame_id="map"), vel=[[1.0, 0.5]], radius=0.3))
        for k in range(5):  # odometry with stamps of its own, never equal to the cloud's
            t_odom = time.time_ns() - 1_000_000
            sim.send_odom(t_odom, yaw=math.pi / 2, pos=(0.0, -4.0 + 0.01 * k))
            spin(0.01)
        wait_for(lambda: len(planner.calls) >= 3, 5, spin, "decisions at the control rate")
        for call in planner.calls:
            dt = (call.wall_ns - t_h) * 1e-9  # ROS time = wall time here
            x, y = call.humans[0, :2]
            assert x == pytest.approx(1.0 + dt, abs=0.01) and y == pytest.approx(2.0 + 0.5 * dt, abs=0.01)
            assert 0.0 <= call.t <= (call.wall_ns - goal_arrival) * 1e-9 + 0.05  # not 1.7e9 s
        # the latest odometry (standing), moved on from its stamp along the commands sent since, (0, 1) m/s at most
        last = planner.calls[-1]
        assert -3.96 - 1e-9 <= last.robot[1] <= -3.96 + (last.wall_ns - t_odom) * 1e-9 + 1e-9
        assert last.robot[0] == pytest.approx(0.0, abs=1e-9)
        assert planner.calls[-1].ids is not None and len(planner.calls[-1].ids) == 1  # a track id without an id field
        c = sim.cmds[-1]
        assert (c.linear.x, c.linear.y) == pytest.approx((1.0, 0.0), abs=1e-12)  # facing +y: (0, 1) is ahead


@pytest.mark.parametrize("silent", ["odom", "humans"])
def test_rate_trigger_each_input_has_its_own_age_check(silent, capfd):
    with ros_context() as (ctx, ex):
        planner = StubPlanner(vx=0.0, vy=1.0, beep=True)
        node, sim, spin = policy_setup(ctx, ex, planner, trigger="rate", control_rate=20.0, observation_timeout=0.3,
                                       cmd_vel_frame="world")
        sim.send_goal(time.time_ns())
        deadline = time.monotonic() + 10
        moving_seen = stop_seen = False
        t_silence = None
        while not stop_seen and time.monotonic() < deadline:
            now = time.time_ns()
            if t_silence is None or silent != "odom":
                sim.send_odom(now)
            if t_silence is None or silent != "humans":
                sim.send_humans(now)
            n = len(sim.cmds)
            spin(0.03)
            new = sim.cmds[n:]
            if t_silence is None and any(c.linear.y == 1.0 for c in new):
                moving_seen, t_silence = True, time.monotonic()
            elif t_silence is not None and new and all(c.linear.y == 0.0 for c in new[-1:]):
                stop_seen = True
        assert moving_seen and stop_seen
        assert time.monotonic() - t_silence >= 0.3 * 0.9  # not before observation_timeout
    err = capfd.readouterr().err
    assert f"/{silent} arrived" in err or f"/{silent} is" in err, err


def test_rate_trigger_estimates_velocities_of_a_detector_cloud():
    with ros_context() as (ctx, ex):
        planner = StubPlanner()
        node, sim, spin = policy_setup(ctx, ex, planner, trigger="rate", control_rate=10.0, default_human_radius=0.25)
        sim.send_goal(time.time_ns())
        t0 = time.time_ns()
        for k in range(6):  # a leg detector: x, y only, no id; two people walking +x and -y at 1 m/s
            t = t0 + k * 100_000_000
            xy = [[1.0 + 0.1 * k, 0.0], [-2.0, 3.0 - 0.1 * k]][::1 if k % 2 else -1]  # row order changes
            sim.humans.publish(conv.detections_to_cloud(xy, Header(stamp=conv.to_time(t), frame_id="map")))
            sim.send_odom(time.time_ns())
            wait_for(lambda t=t: time.time_ns() >= t + 100_000_000, 5, spin, "the next detection period")
        wait_for(lambda: planner.calls, 5, spin, "a decision")
        h = planner.calls[-1].humans
        order = np.argsort(h[:, 0])[::-1]  # the +x walker first
        np.testing.assert_allclose(h[order, 2:4], [[1.0, 0.0], [0.0, -1.0]], atol=1e-3)
        # default_human_radius, widened by the prediction's margin to the tick (sense.tracking.prediction_margin)
        assert h[0, 4] == h[1, 4] and 0.25 < h[0, 4] < 0.25 + prediction_margin(0.3)
        ids = planner.calls[-1].ids
        assert ids is not None and len(set(ids.tolist())) == 2  # nearest-neighbour tracks keep ids


class SideEffectPlanner(StubPlanner):
    """A planner that records every call, the prewarm's (``record=False``) too, with its observe/record flags."""

    def __init__(self, fail_prewarm=False, **kw):
        super().__init__(**kw)
        self.fail_prewarm = fail_prewarm
        self.failed = 0

    def decide(self, robot, humans, t, ids=None, observe=True, record=True):
        if not record and self.fail_prewarm:
            self.failed += 1
            raise RuntimeError("prewarm boom")
        d = self._answer(robot, humans, t, ids)
        self.calls[-1].observe, self.calls[-1].record = observe, record
        return d


WALKER = np.array([[1.0, 2.0, 1.0, 0.5, 0.3]])  # one pedestrian walking at (1, 0.5) m/s


def _rate_run(prewarm, planner, ticks=8):
    with ros_context() as (ctx, ex):
        node, sim, spin = policy_setup(ctx, ex, planner, trigger="rate", control_rate=20.0, prewarm=prewarm,
                                       cmd_vel_frame="world")
        published = []
        publish = node.pub_cmd.publish
        node.pub_cmd.publish = lambda msg: (published.append(msg), publish(msg))  # every /cmd_vel the node sends
        sim.send_goal(time.time_ns())
        t_h = time.time_ns()
        sim.send_humans(t_h, WALKER)  # one cloud: every decision predicts it forward from t_h
        deadline = time.monotonic() + 10
        while node.decisions < ticks and time.monotonic() < deadline:
            sim.send_odom(time.time_ns())
            spin(0.01)
        return node, published, node.latency_stats(), t_h


def test_rate_trigger_prewarm_scores_before_each_tick_without_side_effects():
    planner = SideEffectPlanner(vx=0.0, vy=1.0)
    node, cmds, stats, t_h = _rate_run(0.01, planner)
    warm = [c for c in planner.calls if not c.record]
    real = [c for c in planner.calls if c.record]
    assert len(real) >= 8 and node.decisions == len(real)
    assert len(warm) >= len(real) // 2 and node.prewarms == len(warm)  # one per tick after the first (load: //2)
    assert all(c.observe is False for c in warm)  # never scores responses, never records a beep
    assert len(cmds) == len(real) + node.stops  # a prewarm publishes nothing
    gaps = []
    for w in warm:  # each prewarm is followed by its tick's decision, ~10 ms later, on inputs predicted to it
        nxt = min((c for c in real if c.wall_ns > w.wall_ns), key=lambda c: c.wall_ns, default=None)
        if nxt is None:
            continue
        gaps.append((nxt.wall_ns - w.wall_ns) * 1e-9)
        for c in (w, nxt):  # the pedestrian moved forward to (about) the decision time, not left at t_h
            assert c.humans[0, 0] > WALKER[0, 0] + 0.01
        np.testing.assert_allclose(w.humans[0, :2], nxt.humans[0, :2], atol=0.03)  # the prewarm predicts to the tick
        assert w.t == pytest.approx(nxt.t, abs=0.03) and np.array_equal(w.robot[5:], nxt.robot[5:])
    assert gaps and 0.002 < float(np.median(gaps)) < 0.04, gaps
    assert stats["prewarms"] == len(warm) and stats["prewarm_failures"] == 0
    assert 0.0 <= stats["tick_late_p50_ms"] < 50.0  # measured from the scheduled tick, never negative


def test_rate_trigger_prewarm_off_and_failing_prewarm_harmless():
    planner = SideEffectPlanner(vx=0.0, vy=1.0)
    node, cmds, _, _ = _rate_run(0.0, planner)
    assert all(c.record for c in planner.calls) and node.prewarms == 0
    planner = SideEffectPlanner(vx=0.0, vy=1.0, fail_prewarm=True)
    node, cmds, stats, _ = _rate_run(0.01, planner)
    moving = [c.linear.y == 1.0 for c in cmds]
    assert node.decisions >= 8 and sum(moving) == node.decisions and all(moving[moving.index(True):])  # no stop
    assert planner.failed >= node.decisions // 2 and node.prewarm_failures == planner.failed  # they did run
    assert node.prewarms == 0 and stats["prewarm_failures"] == planner.failed  # each failed quietly


# -- clocks and silence ------------------------------------------------------------------------------
def test_policy_follows_clock_only_when_use_sim_time_unset(capfd):
    from rclpy.node import Node
    from rosgraph_msgs.msg import Clock as ClockMsg

    with ros_context() as (ctx, ex):
        follower, _, spin = policy_setup(ctx, ex, StubPlanner(), use_sim_time=None, trigger="auto")
        pinned = PolicyNode(planner=StubPlanner(), context=ctx,
                            parameter_overrides=[Parameter("use_sim_time", value=False)])
        ex.add_node(pinned)
        spin(0.6)
        assert follower.get_parameter("use_sim_time").value is False and follower._trigger() == "rate"
        clock_node = Node("a_clock", context=ctx)
        ex.add_node(clock_node)
        pub = clock_node.create_publisher(ClockMsg, "/clock", 1)
        pub.publish(ClockMsg(clock=conv.to_time(5 * 10**9)))
        wait_for(lambda: follower.get_parameter("use_sim_time").value, 5, spin, "following /clock")
        assert follower._trigger() == "stamp"
        wait_for(lambda: (pub.publish(ClockMsg(clock=conv.to_time(7 * 10**9))) or
                          follower.get_clock().now().nanoseconds == 7 * 10**9), 5, spin, "simulated time")
        assert pinned.get_parameter("use_sim_time").value is False  # the user's choice stands
        clock_node.destroy_publisher(pub)
        wait_for(lambda: not follower.get_parameter("use_sim_time").value, 5, spin, "back on wall time")
    err = capfd.readouterr().err
    assert err.count("a /clock publisher appeared: following /clock") == 1, err
    assert err.count("back on wall time") == 1, err


@pytest.mark.parametrize("clock", ["wall", "sim_no_clock", "sim_clock_stops"])
def test_silence_stops_the_robot_within_observation_timeout_on_every_clock(clock):
    from rclpy.node import Node
    from rosgraph_msgs.msg import Clock as ClockMsg

    with ros_context() as (ctx, ex):
        planner = StubPlanner(vx=0.0, vy=1.0, beep=True)
        node, sim, spin = policy_setup(ctx, ex, planner, use_sim_time=clock != "wall", observation_timeout=0.4,
                                       cmd_vel_frame="world")
        t = 3 * 10**9 if clock != "wall" else now_ns(node)
        if clock == "sim_clock_stops":  # a simulator that published its clock, then died
            clock_node = Node("dying_sim", context=ctx)
            ex.add_node(clock_node)
            pub = clock_node.create_publisher(ClockMsg, "/clock", 1)
            wait_for(lambda: (pub.publish(ClockMsg(clock=conv.to_time(t))) or now_ns(node) == t), 5, spin,
                     "the simulated clock")
        sim.send_goal(t)
        wait_for(lambda: node.goal is not None, 5, spin, "goal")
        sim.observe(t)
        wait_for(lambda: len(sim.cmds) == 1 and len(sim.beeps) == 1, 5, spin, "a decision")
        assert sim.cmds[0].linear.y == 1.0
        t_reply = time.monotonic()
        wait_for(lambda: len(sim.cmds) == 2 and len(sim.beeps) == 2, 5, spin, "the watchdog's stop")
        assert time.monotonic() - t_reply >= 0.4 * 0.9  # not before observation_timeout of wall time
        assert stopped(sim.cmds[1], sim.beeps[1])
        spin(0.6)
        assert len(sim.cmds) == 2  # one stop per silence


# -- live model switch ----------------------------------------------------------------------------
def test_live_beta_and_model_path_switch(tmp_path, model):
    from l2b_nav.learn.planner import bundled_model_path

    with ros_context() as (ctx, ex):
        node, sim, spin = policy_setup(ctx, ex, StubPlanner(), beta=0.2)
        node.planner = None  # replaced below by a real model: policy_setup wants a stub for its calls list
        node._install(__import__("l2b_nav.learn.planner", fromlist=["load_planner"]).load_planner(
            "l2b_sarl", 0.2, num_threads=1))
        old = node.planner
        assert node.set_parameters([Parameter("beta", value=0.4)])[0].successful
        assert node.planner is not old and node.planner.meta["beta"] == 0.4 and node.p["beta"] == 0.4
        # between two decisions: the next observation is decided by the new model
        t = now_ns(node)
        sim.send_goal(t)
        wait_for(lambda: node.goal is not None, 5, spin, "goal")
        sim.observe(t)
        wait_for(lambda: sim.cmds, 5, spin, "a decision with the new model")
        assert node.decisions == 1
        # a beta without a bundled model: refused with the reason, the old model kept
        cur = node.planner
        res = node.set_parameters([Parameter("beta", value=0.35)])[0]
        assert not res.successful and str(bundled_model_path("l2b_sarl", 0.35)) in res.reason
        assert "\n" not in res.reason and node.planner is cur and node.get_parameter("beta").value == 0.4
        # out of range: refused, old setting kept
        res = node.set_parameters([Parameter("beta", value=0.9)])[0]
        assert not res.successful and node.get_parameter("beta").value == 0.4
        res = node.set_parameters([Parameter("beta", value=1)])[0]  # an integer
        assert not res.successful and node.get_parameter("beta").value == 0.4
        # model_path: a corrupt file is refused, a good one is loaded
        bad = tmp_path / "bad.pt"
        bad.write_bytes(b"junk")
        res = node.set_parameters([Parameter("model_path", value=str(bad))])[0]
        assert not res.successful and str(bad) in res.reason and node.planner is cur
        assert node.set_parameters([Parameter("model_path", value=str(model))])[0].successful
        assert node.planner is not cur and node.p["model_path"] == str(model)
        # with model_path set, beta alone cannot pick a bundled model
        res = node.set_parameters([Parameter("beta", value=0.1)])[0]
        assert not res.successful and "model_path" in res.reason
        assert node.set_parameters_atomically([Parameter("model_path", value=""),
                                               Parameter("beta", value=0.1)]).successful
        assert node.planner.meta["beta"] == 0.1


def test_the_models_own_settings_are_used_and_follow_a_model_switch(tmp_path):
    """The planner's settings from its model's metadata (compliance prior, response pooling, beep outcomes) are
    used as they are: no policy parameter overrides them, and a model switch brings the new model's own."""
    from l2b_nav.learn.planner import MODELS_DIR, bundled_model_path, load_planner

    meta = json.loads(bundled_model_path("l2b_sarl", 0.2).with_suffix(".json").read_text())
    pooled = load_planner("l2b_sarl", 0.2, num_threads=1)
    pooled.response_pooling = 2.0
    path = pooled.save(tmp_path / "pooled.pt")
    old = str(MODELS_DIR / "l2b_sarl_beta0.2_paperworld.pt")  # a model that predates beep_outcomes: off
    with ros_context() as (ctx, ex):
        node = PolicyNode(planner=load_planner("l2b_sarl", 0.2, num_threads=1), context=ctx,
                          parameter_overrides=[Parameter("use_sim_time", value=False)])
        ex.add_node(node)
        for name in ("assumed_compliance", "response_pooling", "beep_outcomes"):
            assert not node.has_parameter(name), name
        p = node.planner
        assert (p.compliance_prior, p.response_pooling, p.beep_outcomes) == (
            meta["compliance_prior"], meta["response_pooling"], meta["beep_outcomes"])
        assert node.set_parameters([Parameter("model_path", value=str(path))])[0].successful
        assert node.planner.response_pooling == 2.0 and node.planner.new_tracker().pooling == 2.0
        assert node.set_parameters([Parameter("model_path", value=old)])[0].successful
        assert node.planner.beep_outcomes is False
        assert node.set_parameters([Parameter("model_path", value="")])[0].successful
        p = node.planner
        assert (p.compliance_prior, p.response_pooling, p.beep_outcomes) == (
            meta["compliance_prior"], meta["response_pooling"], meta["beep_outcomes"])


def test_stall_window_sets_the_planners_guard_live():
    """stall_window (default 2.0, learn.progress.DEPLOYED_WINDOW; 0 = off) reaches the planner at start, after a
    change and after a model switch; an out-of-range value is refused with the old one kept."""
    from l2b_nav.learn.planner import load_planner

    with ros_context() as (ctx, ex):
        default = PolicyNode(planner=load_planner("l2b_sarl", 0.2, num_threads=1), context=ctx,
                             parameter_overrides=[Parameter("use_sim_time", value=False)])
        ex.add_node(default)
        assert default.get_parameter("stall_window").value == 2.0 == default.planner.stall_window
        planner = load_planner("l2b_sarl", 0.2, num_threads=1, stall_window=7.0)  # the node's value wins
        node = PolicyNode(planner=planner, context=ctx, parameter_overrides=[
            Parameter("use_sim_time", value=False), Parameter("stall_window", value=1.5)])
        ex.add_node(node)
        assert node.planner.stall_window == 1.5
        assert node.set_parameters([Parameter("stall_window", value=2.5)])[0].successful
        assert node.planner.stall_window == 2.5
        res = node.set_parameters([Parameter("stall_window", value=-1.0)])[0]
        assert not res.successful and node.planner.stall_window == 2.5
        assert node.set_parameters([Parameter("beta", value=0.4)])[0].successful  # a new model keeps the guard
        assert node.planner.meta["beta"] == 0.4 and node.planner.stall_window == 2.5


def test_goal_tiebreak_reaches_the_planner_live():
    """goal_tiebreak (default 0.01, learn.progress.DEPLOYED_TIEBREAK; 0 = off) reaches the planner at start, after
    a change and after a model switch; an out-of-range value is refused with the old one kept."""
    from l2b_nav.learn.planner import load_planner

    with ros_context() as (ctx, ex):
        node = PolicyNode(planner=load_planner("l2b_sarl", 0.2, num_threads=1, goal_tiebreak=0.5), context=ctx,
                          parameter_overrides=[Parameter("use_sim_time", value=False)])
        ex.add_node(node)
        assert node.get_parameter("goal_tiebreak").value == 0.01 == node.planner.goal_tiebreak  # the node's value
        node.planner._guard.observe(0.0, 8.0)
        node.planner._guard.observe(2.0, 8.0)  # engaged: 2 s without progress
        assert node.set_parameters([Parameter("goal_tiebreak", value=0.0)])[0].successful
        assert node.planner.goal_tiebreak == 0.0 and node.planner._guard.engaged  # the guard's history is kept
        assert node.set_parameters([Parameter("goal_tiebreak", value=0.02)])[0].successful
        res = node.set_parameters([Parameter("goal_tiebreak", value=1.5)])[0]
        assert not res.successful and node.planner.goal_tiebreak == 0.02
        assert node.set_parameters([Parameter("beta", value=0.4)])[0].successful
        assert node.planner.meta["beta"] == 0.4 and node.planner.goal_tiebreak == 0.02


# -- end to end --------------------------------------------------------------------------------------
def test_beep_reaches_crowd_sim_end_to_end_without_use_sim_time():
    """The card's commands: crowd_sim + policy with no extra flag (the policy follows /clock)."""
    with ros_context() as (ctx, ex):
        sim_node(ctx, ex, num_humans=5, episodes=1)
        planner = StubPlanner(vx=0.0, vy=1.0, beep=True)  # world +y: straight to the goal
        pol = PolicyNode(planner=planner, context=ctx)  # no use_sim_time, no trigger
        ex.add_node(pol)
        fake = FakePolicy(ctx, ex)  # only listens (never replies)
        seen = []
        fake.node.create_subscription(Bool, "beep", lambda m: seen.append(m.data), CMD_QOS)
        spin = spinner(ex)
        wait_for(lambda: fake.episodes, 20, spin, "an episode")
        assert pol.get_parameter("use_sim_time").value is True and pol._trigger() == "stamp"
        ep = fake.episodes[0]
        # at most one stop (no beep) while the policy waited on wall time for inputs, then one beep per step
        assert seen[seen.index(True):] == [True] * ep["steps"] and seen.count(False) <= 1
        assert ep["beeps"] == ep["steps"] > 0 and ep["cmd_timeouts"] == 0
        assert pol.latency_stats()["decisions"] == ep["steps"]
        # /odom (REP 105): facing the goal (+y), the body-frame twist points ahead; the body-frame
        # commands, read back by crowd_sim in the same convention, drive the robot straight to +y
        assert all(m.pose.pose.orientation.z == pytest.approx(math.sin(math.pi / 4)) for m in fake.odom)
        assert all(abs(m.twist.twist.linear.y) < 1e-9 for m in fake.odom)
        xs = [m.pose.pose.position.x for m in fake.odom]
        ys = [m.pose.pose.position.y for m in fake.odom]
        assert max(map(abs, xs)) < 1e-9 and np.diff(ys) == pytest.approx(0.25)


def test_site_memory_starts_a_trusted_site_with_the_trusting_model_and_survives_a_model_switch(capfd):
    """site_memory: the node decides with a learn.handover.Handover whose learn.site.SiteMemory (fixed settings:
    trust 0.95, window 250, the bundled trusting model, no probing beeps) lasts across goals and model switches; the
    guards reach the loaded (robust) model; the site settings are set at start; the verdict is logged when it
    changes."""
    from l2b_nav.learn.handover import Handover
    from l2b_nav.learn.site import SITE_TRUST, SITE_WINDOW

    with ros_context() as (ctx, ex):
        node = PolicyNode(context=ctx, parameter_overrides=[
            Parameter("site_memory", value=True), Parameter("use_sim_time", value=False),
            Parameter("stall_window", value=3.0)])
        ex.add_node(node)
        h = node.planner
        assert isinstance(h, Handover) and h.verdict == "unknown" and h.state == "judging"
        assert h.answers == 2  # learn.site.site_handover: two answers
        assert (h.site.trust, h.site.window) == (SITE_TRUST, SITE_WINDOW) == (0.95, 250)
        assert h.site.episodes == 0  # the warm-up decisions are no goal of the site
        assert h.robust.meta["beta"] == 0.2 and h.meta["handover_to"]["beta"] == 0.2 and h.trusting is not h.robust
        assert h.robust.stall_window == 3.0 and h.robust.guard is h.trusting.guard
        assert h.tracker.prior == h.robust.compliance_prior == 0.5  # the model's own, in the shared tracker
        assert node.set_parameters([Parameter("goal_tiebreak", value=0.05)])[0].successful
        assert h.robust.goal_tiebreak == h.trusting.goal_tiebreak == 0.05
        for name in ("trusting_model_path", "site_trust", "site_window", "site_probe"):
            assert not node.has_parameter(name), name
        site = h.site
        site.remember([1.0] * 100)  # a hundred pedestrians seen to respond over the past goals
        node._reset_planner()  # a new goal
        assert h.state == "trusting" and h.handed_over == 0.0 and not h.trusting.response_tracking
        assert node.set_parameters([Parameter("beta", value=0.4)])[0].successful  # a model switch
        assert node.planner is not h and node.planner.site is site and node.planner.state == "trusting"
        assert node.planner.robust.meta["beta"] == 0.4
        res = node.set_parameters([Parameter("site_memory_file", value="x.json")])[0]
        assert not res.successful and "read-only" in res.reason and node.site.path == ""
    err = capfd.readouterr().err
    assert "site: unknown (0 of 0 observed" in err and "site: trusted (100 of 100 observed" in err
    assert ("site_memory: trusting_model=l2b_sarl_beta0.2_paperworld.pt trust=0.95 window=250 "
            "site_memory_file=(none)") in err


def test_site_memory_file_keeps_the_site_across_restarts_and_refuses_a_corrupt_file(tmp_path, capfd):
    """site_memory_file: written at start and after every goal (the goal in progress at shutdown too), read by the
    next start, which then trusts the site from its first goal; a corrupt or unwritable file stops the start with
    one line naming it."""
    import json

    path = tmp_path / "site.json"
    overrides = [Parameter("site_memory", value=True), Parameter("site_memory_file", value=str(path)),
                 Parameter("use_sim_time", value=False)]
    with ros_context() as (ctx, _ex):
        node = PolicyNode(context=ctx, parameter_overrides=overrides)
        assert json.loads(path.read_text())["episodes"] == 0  # created at start
        node.planner.site.remember([1.0] * 40)  # forty responsive pedestrians on past goals
        node._reset_planner()  # the next goal: written
        assert json.loads(path.read_text())["observed"] == 40
        site, save = node.planner.site, node.planner.site.save

        def full_disk(_path):
            raise OSError(28, "No space left on device")

        site.save = full_disk
        for _ in range(2):
            site.remember([1.0] * 30)
            node._reset_planner()  # a failed write: logged once, the memory kept
        assert site.observed == 100 and json.loads(path.read_text())["observed"] == 40
        site.save = save
        node.destroy_node()  # shutdown: written
        saved = json.loads(path.read_text())
        assert saved["observed"] == 100 and saved["verdict"] == "trusted"
        again = PolicyNode(context=ctx, parameter_overrides=overrides)
        assert again.planner.site.observed == 100 and again.planner.state == "trusting"  # trusted from goal one
        again.destroy_node()
        path.write_text('{"format": "l2b_nav.site_memory/1", "verdicts": "1x"}')
        with pytest.raises(ParameterError) as e:
            PolicyNode(context=ctx, parameter_overrides=overrides)
        assert "\n" not in str(e.value) and f"site_memory_file={str(path)!r} is invalid" in str(e.value)
        assert "delete it" in str(e.value)
        bad = tmp_path / "no_such_folder" / "site.json"
        with pytest.raises(ParameterError, match="cannot be written"):
            PolicyNode(context=ctx, parameter_overrides=[Parameter("site_memory", value=True),
                                                         Parameter("site_memory_file", value=str(bad))])
    err = capfd.readouterr().err
    assert f"site memory read from {path}: 3 goals, 100 observed" in err
    assert err.count("site memory not written") == 1 and "No space left on device" in err


def test_site_memory_needs_an_l2b_sarl_model():
    with ros_context() as (ctx, _ex):
        with pytest.raises(ParameterError, match="site_memory=True is invalid with policy='sarl'") as e:
            PolicyNode(context=ctx, parameter_overrides=[Parameter("site_memory", value=True),
                                                         Parameter("policy", value="sarl")])
        assert "\n" not in str(e.value) and "site_memory:=false" in str(e.value)
