"""In-process tests of the crowd_sim and policy nodes (private contexts, deadlines instead of sleeps)."""
from __future__ import annotations

import json
import math
from types import SimpleNamespace

import numpy as np
import pytest
import yaml

pytest.importorskip("rclpy")
from geometry_msgs.msg import Twist  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from std_msgs.msg import Bool, Header, String  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402

from l2b_nav.ros import conversions as conv  # noqa: E402
from l2b_nav.ros.crowd_sim_node import CMD_QOS, EPISODE_QOS, LATCHED_QOS, OBS_QOS, CrowdSimNode  # noqa: E402
from l2b_nav.ros.params import ENV_SPECS, ParameterError  # noqa: E402
from l2b_nav.ros.policy_node import PolicyNode  # noqa: E402
from l2b_nav.sim.config import EnvConfig  # noqa: E402

from .ros_util import REPO, ros_context, spinner, wait_for  # noqa: E402


class StubPlanner:
    """Planner stand-in: a fixed decision (or a failure), recording what it was asked."""

    def __init__(self, vx=0.0, vy=1.0, beep=False, fail=False):
        self.env_cfg, self.meta, self.actions = EnvConfig(), {"policy": "stub"}, list(range(17))
        self.vx, self.vy, self.beep, self.fail = vx, vy, beep, fail
        self.calls = []

    def decide(self, robot, humans, t):
        self.calls.append((np.array(robot), np.array(humans), t))
        if self.fail:
            raise RuntimeError("boom")
        return SimpleNamespace(vx=self.vx, vy=self.vy, beep=self.beep, action=0)


class FakePolicy:
    """A test node on the policy side of crowd_sim: records observations, replies on demand."""

    def __init__(self, ctx, ex, auto_reply=None):
        from rclpy.node import Node

        self.node = Node("fake_policy", context=ctx)
        self.cmd = self.node.create_publisher(Twist, "cmd_vel", CMD_QOS)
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


# -- policy ----------------------------------------------------------------------------------------
class FakeSim:
    """A test node on the crowd_sim side of the policy: publishes observations, records replies."""

    def __init__(self, ctx, ex):
        from rclpy.node import Node

        self.node = Node("fake_sim", context=ctx)
        self.humans = self.node.create_publisher(conv.PointCloud2, "humans", OBS_QOS)
        self.odom = self.node.create_publisher(conv.Odometry, "odom", OBS_QOS)
        self.goal = self.node.create_publisher(conv.PoseStamped, "goal", LATCHED_QOS)
        self.cmds, self.beeps = [], []
        self.node.create_subscription(Twist, "cmd_vel", self.cmds.append, CMD_QOS)
        self.node.create_subscription(Bool, "beep", lambda m: self.beeps.append(m.data), CMD_QOS)
        ex.add_node(self.node)

    def ready(self):
        return (self.humans.get_subscription_count() and self.odom.get_subscription_count()
                and self.goal.get_subscription_count())

    def observe(self, stamp_ns, humans=None, cloud=None):
        h = Header(stamp=conv.to_time(stamp_ns), frame_id="map")
        self.odom.publish(conv.robot_to_odom([0.0, -4.0], [0.0, 0.0], h))
        self.humans.publish(cloud if cloud is not None else
                            conv.humans_to_cloud(np.array([[1.0, 0.0, 0.0, 0.0, 0.3]]) if humans is None else
                                                 humans, h))

    def send_goal(self, stamp_ns=0):
        self.goal.publish(conv.goal_to_pose([0.0, 4.0], Header(stamp=conv.to_time(stamp_ns), frame_id="map")))


def policy_setup(ctx, ex, planner, **params):
    params.setdefault("use_sim_time", False)
    node = PolicyNode(planner=planner, context=ctx,
                      parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])
    ex.add_node(node)
    planner.calls.clear()  # drop the warm-up decisions
    sim = FakeSim(ctx, ex)
    spin = spinner(ex)
    wait_for(sim.ready, 10, spin, "policy subscriptions")
    return node, sim, spin


def now_ns(node):
    return node.get_clock().now().nanoseconds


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


def test_one_reply_per_stamp_with_goal_time_and_beep():
    with ros_context() as (ctx, ex):
        planner = StubPlanner(vx=0.5, vy=0.5, beep=True)
        node, sim, spin = policy_setup(ctx, ex, planner)
        t0 = now_ns(node)
        sim.send_goal(t0)
        wait_for(lambda: node.goal is not None, 5, spin, "goal")
        for k in range(3):
            sim.observe(t0 + k * 250_000_000)
            wait_for(lambda k=k: len(sim.cmds) == k + 1 and len(sim.beeps) == k + 1, 5, spin, "one reply")
        spin(0.1)
        assert len(sim.cmds) == 3 and sim.beeps == [True, True, True]
        assert (sim.cmds[0].linear.x, sim.cmds[0].linear.y) == (0.5, 0.5)
        assert [c[2] for c in planner.calls] == pytest.approx([0.0, 0.25, 0.5])
        robot = planner.calls[0][0]
        assert robot.tolist() == [0.0, -4.0, 0.0, 0.0, 0.3, 0.0, 4.0, 1.0, 0.0, 1.0]
        sim.observe(t0)  # an old stamp again: no second reply
        spin(0.2)
        assert len(sim.cmds) == 3


def test_policy_starts_over_when_stamps_jump_back():
    with ros_context() as (ctx, ex):
        node, sim, spin = policy_setup(ctx, ex, StubPlanner(), use_sim_time=True)  # ROS time 0: never stale
        t = 100 * 10**9
        sim.send_goal(t)
        wait_for(lambda: node.goal is not None, 5, spin, "goal")
        sim.observe(t + 250_000_000)
        wait_for(lambda: len(sim.cmds) == 1 and len(sim.beeps) == 1, 5, spin, "first reply")
        assert sim.cmds[0].linear.y == 1.0
        sim.send_goal(0)  # a new simulation: stamps from 0 again
        wait_for(lambda: node.goal[0] == 0, 5, spin, "new goal")
        sim.observe(0)
        wait_for(lambda: len(sim.cmds) == 2 and len(sim.beeps) == 2, 5, spin, "reply after the restart")
        assert sim.cmds[1].linear.y == 1.0


@pytest.mark.parametrize("case", ["no_goal", "bad_cloud", "missing_field", "wrong_datatype", "nan_cloud", "stale",
                                  "decision_fails"])
def test_policy_safety_stops(case):
    with ros_context() as (ctx, ex):
        planner = StubPlanner(vx=0.0, vy=1.0, beep=True, fail=case == "decision_fails")
        node, sim, spin = policy_setup(ctx, ex, planner, observation_timeout=0.5)
        t = now_ns(node)
        if case != "no_goal":
            sim.send_goal(t - 10**9 if case == "stale" else t)
            wait_for(lambda: node.goal is not None, 5, spin, "goal")
        cloud = None
        if case == "bad_cloud":
            cloud = conv.humans_to_cloud(np.zeros((2, 5)) + 0.3, Header(stamp=conv.to_time(t)))
            cloud.point_step = 27
        elif case == "missing_field":
            cloud = conv.humans_to_cloud(np.zeros((2, 5)) + 0.3, Header(stamp=conv.to_time(t)))
            cloud.fields = [f for f in cloud.fields if f.name != "radius"]
        elif case == "wrong_datatype":
            cloud = conv.humans_to_cloud(np.zeros((2, 5)) + 0.3, Header(stamp=conv.to_time(t)))
            cloud.fields[0].datatype = 8  # FLOAT64
        elif case == "nan_cloud":
            h = np.array([[1.0, math.nan, 0.0, 0.0, 0.3]])
            cloud = conv.humans_to_cloud(h, Header(stamp=conv.to_time(t)))
        sim.observe(t - 10**9 if case == "stale" else t, cloud=cloud)
        wait_for(lambda: sim.cmds and sim.beeps, 5, spin, "a stop")
        c = sim.cmds[0]
        assert (c.linear.x, c.linear.y) == (0.0, 0.0) and sim.beeps[0] is False
        # still alive: a good observation afterwards is decided normally
        if case not in ("no_goal", "decision_fails"):
            t2 = now_ns(node)
            sim.observe(t2)
            wait_for(lambda: len(sim.cmds) >= 2 and len(sim.beeps) >= 2, 5, spin, "a decision")
            assert sim.cmds[-1].linear.y == 1.0 and sim.beeps[-1] is True


def test_beep_reaches_crowd_sim_end_to_end():
    with ros_context() as (ctx, ex):
        sim_node(ctx, ex, num_humans=5, episodes=1)
        planner = StubPlanner(vx=0.0, vy=1.0, beep=True)
        pol = PolicyNode(planner=planner, context=ctx, parameter_overrides=[Parameter("use_sim_time", value=True)])
        ex.add_node(pol)
        fake = FakePolicy(ctx, ex)  # only listens (never replies)
        seen = []
        fake.node.create_subscription(Bool, "beep", lambda m: seen.append(m.data), CMD_QOS)
        spin = spinner(ex)
        wait_for(lambda: fake.episodes, 20, spin, "an episode")
        assert seen and all(seen)
        assert fake.episodes[0]["beeps"] == fake.episodes[0]["steps"] > 0
        assert fake.episodes[0]["cmd_timeouts"] == 0
        assert pol.latency_stats()["decisions"] == fake.episodes[0]["steps"]
