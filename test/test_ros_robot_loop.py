"""``eval --loop robot`` against the policy node's ``rate`` trigger over ROS, on simulated time (issue 39 item 2).

A world node of this test runs the robot loop's world (0.05 s substeps, a reading of the pedestrians and the odometry
every 0.25 s) and hands each reading to the policy node 0.1 s of simulated time after it was taken: it publishes the
reading, waits until the node holds it, then moves /clock to the node's next control tick and waits for that tick's
/cmd_vel and /beep, which then drive the world until the next tick. The node runs as on a robot (trigger rate,
TwistStamped commands); only its clock is simulated. Every tick's command and beep must be the offline loop's.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from geometry_msgs.msg import TwistStamped
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock as ClockMsg
from std_msgs.msg import Bool, Header

from l2b_nav.eval.cli import _load_trained
from l2b_nav.eval.robot_loop import run_loop
from l2b_nav.eval.runner import episode_env
from l2b_nav.learn.planner import bundled_model_path, load_planner
from l2b_nav.ros import conversions as conv
from l2b_nav.ros.crowd_sim_node import CLOCK_QOS, CMD_QOS, LATCHED_QOS, OBS_QOS
from l2b_nav.ros.policy_node import PolicyNode
from l2b_nav.sim.scenario import case_rng, circle_crossing
from l2b_nav.sim.world import World

from .ros_util import ros_context, spinner, wait_for

LATENCY_NS = 100_000_000  # the reading is 0.1 s old at its tick
PERIOD_NS = 250_000_000  # the node's control period (control_rate 4 Hz = 1 / time_step)
SUBSTEPS = 5
T0_NS = 2 * 1_000_000_000 - LATENCY_NS  # episode start: ticks fall on the node's timer (multiples of 0.25 s)
CASE, HUMANS = 3, 10


def _node_run(planner, cfg, kinematics: str) -> list[tuple[int, tuple[float, float], bool]]:
    """The episode of CASE with the policy node deciding over ROS: (tick [ns from the start], command, beep)."""
    from rclpy.node import Node

    profile = {"kinematics": kinematics, "robot_radius": cfg.robot_radius, "v_pref": cfg.v_pref}
    if kinematics == "unicycle":
        profile.update(omega_max=cfg.omega_max, accel_max=cfg.accel_max, angular_accel_max=cfg.angular_accel_max)
    world = World(cfg.replace(time_step=cfg.time_step / SUBSTEPS), circle_crossing(cfg, case_rng("test", CASE)))
    d = world.robot_goal - world.robot_pos
    yaw0 = math.atan2(d[1], d[0])  # crowd_sim's holonomic robot faces its goal and never turns
    with ros_context() as (ctx, ex):
        spin = spinner(ex)
        policy = PolicyNode(planner=planner, context=ctx, parameter_overrides=[
            Parameter("use_sim_time", value=True), Parameter("trigger", value="rate"),
            Parameter("cmd_vel_stamped", value=True), Parameter("observation_timeout", value=5.0),
            *(Parameter(k, value=v) for k, v in profile.items())])
        sim = Node("loop_world", context=ctx)
        pub_h = sim.create_publisher(conv.PointCloud2, "humans", OBS_QOS)
        pub_o = sim.create_publisher(conv.Odometry, "odom", OBS_QOS)
        pub_g = sim.create_publisher(conv.PoseStamped, "goal", LATCHED_QOS)
        pub_c = sim.create_publisher(ClockMsg, "clock", CLOCK_QOS)
        cmds, beeps = [], []
        sim.create_subscription(TwistStamped, "cmd_vel", cmds.append, CMD_QOS)
        sim.create_subscription(Bool, "beep", lambda m: beeps.append(m.data), CMD_QOS)
        for n in (policy, sim):
            ex.add_node(n)
        wait_for(lambda: pub_h.get_subscription_count() and pub_o.get_subscription_count()
                 and pub_c.get_subscription_count() and len(sim.get_publishers_info_by_topic("/beep")), 30, spin,
                 "the policy node")
        pub_c.publish(ClockMsg(clock=conv.to_time(T0_NS)))
        pub_g.publish(conv.goal_to_pose(world.robot_goal, Header(stamp=conv.to_time(T0_NS), frame_id="map")))
        wait_for(lambda: policy.goal is not None and policy.get_clock().now().nanoseconds == T0_NS, 30, spin,
                 "the goal and the clock")
        ticks, j, reading = [], 0, None
        lag = LATENCY_NS // (PERIOD_NS // SUBSTEPS)
        while not world.done:
            if j % SUBSTEPS == 0:
                reading = (T0_NS + j * PERIOD_NS // SUBSTEPS, world.human_states(), world.robot_pos.copy(),
                           world.robot_vel.copy(), world.robot_theta if kinematics == "unicycle" else yaw0,
                           world.robot_omega)
            if j >= lag and (j - lag) % SUBSTEPS == 0:  # the node's tick, on the reading taken lag substeps ago
                stamp, states, pos, vel, yaw, omega = reading
                header = Header(stamp=conv.to_time(stamp), frame_id="map")
                pub_o.publish(conv.robot_to_odom(pos, vel, header, yaw, "base_link", omega))
                pub_h.publish(conv.humans_to_cloud(states, header))
                wait_for(lambda s=stamp: policy.humans is not None and policy.humans.stamp == s
                         and policy.odom is not None and policy.odom.stamp == s, 30, spin, "the reading")
                tick = T0_NS + j * PERIOD_NS // SUBSTEPS
                assert tick % PERIOD_NS == 0
                pub_c.publish(ClockMsg(clock=conv.to_time(tick)))
                wait_for(lambda t=tick: any(conv.to_ns(c.header.stamp) == t for c in cmds) and len(beeps) == len(cmds),
                         30, spin, f"the command of the tick at {tick * 1e-9:.2f} s")
                assert conv.to_ns(cmds[-1].header.stamp) == tick
                tw = cmds[-1].twist
                cmd = (tw.linear.x, tw.angular.z) if kinematics == "unicycle" else \
                    conv.rotate(tw.linear.x, tw.linear.y, yaw)
                ticks.append((tick - T0_NS, cmd, bool(beeps[-1])))
                beep_left = SUBSTEPS if beeps[-1] else 0
            command = ticks[-1][1] if ticks else (0.0, 0.0)
            world.step(*command, bool(ticks) and beep_left > 0)
            beep_left = max(0, beep_left - 1) if ticks else 0
            j += 1
    return ticks, world.metrics.outcome


@pytest.mark.parametrize("kinematics", ["holonomic", "unicycle"])
def test_offline_robot_loop_gives_the_nodes_commands_on_sim_time(model, kinematics):
    env_set = {} if kinematics == "holonomic" else {"kinematics": "unicycle"}
    path = model if kinematics == "holonomic" else bundled_model_path("l2b_sarl", 0.2, "unicycle")
    offline = _load_trained("l2b_sarl", None, path, env_set)  # the node's guards
    cfg = episode_env(offline, HUMANS)
    trace = {}
    [world] = run_loop(offline, cfg, [CASE], LATENCY_NS * 1e-9, "test", trace=trace)
    ticks, outcome = _node_run(load_planner(policy="l2b_sarl", model_path=path, num_threads=1), cfg, kinematics)
    assert [t for t, _, _ in ticks] == [t for t, _, _ in trace[CASE]]
    assert [b for _, _, b in ticks] == [b for _, _, b in trace[CASE]]
    np.testing.assert_allclose([c for _, c, _ in ticks], [c for _, c, _ in trace[CASE]], rtol=0, atol=1e-9)
    assert outcome == world.metrics.outcome
    assert len(ticks) > 20 and len({c for _, c, _ in trace[CASE]}) > 2  # a whole episode, and it steers
