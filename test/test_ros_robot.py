"""The policy driven like on a robot: crowd_sim in realtime mode behind a relay that re-publishes its
odometry at 50 Hz and its pedestrians at 10 Hz on wall-clock stamps of their own (no velocities, no
ids: a leg detector), no /clock. The robot must still reach its goal."""
from __future__ import annotations

import json
import os

from geometry_msgs.msg import Twist
from rclpy.parameter import Parameter
from std_msgs.msg import String

from l2b_nav.learn.planner import load_planner
from l2b_nav.ros.crowd_sim_node import CMD_QOS, EPISODE_QOS, CrowdSimNode
from l2b_nav.ros.policy_node import PolicyNode
from l2b_nav.ros.sensor_relay import SensorRelay

from .ros_util import ros_context, spinner, wait_for

SIM_REMAPS = ["--ros-args", "-r", "humans:=sim/humans", "-r", "odom:=sim/odom", "-r", "goal:=sim/goal",
              "-r", "clock:=sim/clock"]
FIRST_CASE = int(os.environ.get("L2B_ROBOT_TEST_CASE", "3"))  # other cases: for trying, not for CI
SUBSTEPS = int(os.environ.get("L2B_ROBOT_TEST_SUBSTEPS", "5"))  # the world moves in 0.05 s steps


def test_robot_like_feed_reaches_the_goal(model):
    from rclpy.node import Node

    planner = load_planner(policy="l2b_sarl", model_path=model, num_threads=1)
    env = planner.env_cfg.replace(num_humans=5)
    with ros_context() as (ctx, ex):
        sim = CrowdSimNode(context=ctx, cli_args=SIM_REMAPS, parameter_overrides=[
            *(Parameter(k, value=v) for k, v in env.to_dict().items()), Parameter("mode", value="realtime"),
            Parameter("episodes", value=1), Parameter("first_case", value=FIRST_CASE),
            Parameter("cmd_timeout", value=1.0), Parameter("substeps", value=SUBSTEPS)])
        relay = SensorRelay(context=ctx, parameter_overrides=[Parameter("velocities", value=False),
                                                              Parameter("ids", value=False)])
        policy = PolicyNode(planner=planner, context=ctx)  # as on a robot: no use_sim_time, no trigger
        listener = Node("listener", context=ctx)
        records, cmd_count = [], [0]
        listener.create_subscription(String, "crowd_sim/episode", lambda m: records.append(json.loads(m.data)),
                                     EPISODE_QOS)
        listener.create_subscription(Twist, "cmd_vel", lambda m: cmd_count.__setitem__(0, cmd_count[0] + 1),
                                     CMD_QOS)
        for n in (sim, relay, policy, listener):
            ex.add_node(n)
        wait_for(lambda: records, 60, spinner(ex), "the episode record")
        ep = records[0]
        assert policy.get_parameter("use_sim_time").value is False and policy._trigger() == "rate"
        # odometry comes faster than pedestrians (50 vs 10 Hz nominal; a loaded machine slips the fast timer)
        assert relay.published["humans"] > 0 and relay.published["odom"] > 2 * relay.published["humans"]
        assert policy.decisions > 0.8 * ep["steps"] / SUBSTEPS  # about one decision per time_step (4 Hz)
        assert cmd_count[0] >= policy.decisions
        assert ep["result"] == "success", ep
