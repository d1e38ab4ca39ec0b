"""learn.robot_loop.RateLoop.reckon: the robot moved from its odometry's stamp to the tick along the commands sent."""
import math
from types import SimpleNamespace

import numpy as np
import pytest

from l2b_nav.learn.robot_loop import HISTORY_NS, RateLoop
from l2b_nav.sim.config import EnvConfig

MS = 1_000_000


def odom(stamp_ms, pos=(0.0, 0.0), vel=(0.0, 0.0), yaw=0.0, omega=0.0):
    return SimpleNamespace(stamp=stamp_ms * MS, pos=np.array(pos), vel=np.array(vel), yaw=yaw, omega=omega)


def test_holonomic_reckoning_follows_the_odometry_then_each_command():
    loop = RateLoop(EnvConfig(), 0.25, 1.0)
    loop.sent((0.0, 1.0), 100 * MS)
    pos, vel, yaw, omega = loop.reckon(odom(0, vel=(1.0, 0.0)), 300 * MS)
    assert pos == pytest.approx([0.1, 0.2]) and vel == pytest.approx([0.0, 1.0]) and yaw == 0.0
    loop.sent((-0.5, 0.0), 200 * MS)
    pos, vel, _, _ = loop.reckon(odom(0, vel=(1.0, 0.0)), 300 * MS)
    assert pos == pytest.approx([0.1 - 0.05, 0.1]) and vel == pytest.approx([-0.5, 0.0])
    # commands sent before the odometry's stamp are in the odometry already (its own velocity); fresh odometry is
    # taken as it is
    pos, vel, _, _ = loop.reckon(odom(250, pos=(2.0, 2.0), vel=(0.3, 0.0)), 300 * MS)
    assert pos == pytest.approx([2.015, 2.0]) and vel == pytest.approx([0.3, 0.0])
    pos, vel, _, _ = loop.reckon(odom(300, pos=(2.0, 2.0), vel=(0.3, 0.0)), 300 * MS)
    assert pos == pytest.approx([2.0, 2.0]) and vel == pytest.approx([0.3, 0.0])


def test_unicycle_reckoning_drives_the_exact_arc():
    loop = RateLoop(EnvConfig(kinematics="unicycle"), 0.25, 1.0)
    loop.sent((1.0, math.pi), 0)  # half a turn per second: a circle of radius 1 / pi
    pos, vel, yaw, omega = loop.reckon(odom(0, vel=(0.5, 0.0)), 1000 * MS)
    assert pos == pytest.approx([0.0, 2.0 / math.pi]) and abs(abs(yaw) - math.pi) < 1e-9
    assert vel == pytest.approx([-1.0, 0.0], abs=1e-9) and omega == pytest.approx(math.pi)
    # before the first command after the stamp, the odometry's own motion: speed along the heading, its turn rate
    loop = RateLoop(EnvConfig(kinematics="unicycle"), 0.25, 1.0)
    pos, vel, yaw, omega = loop.reckon(odom(0, vel=(0.0, 0.8), yaw=math.pi / 2), 500 * MS)
    assert pos == pytest.approx([0.0, 0.4], abs=1e-12) and yaw == pytest.approx(math.pi / 2) and omega == 0.0


@pytest.mark.parametrize("kinematics", ["holonomic", "unicycle"])
def test_reckoning_reaches_each_command_at_the_robots_acceleration_limits(kinematics):
    """A robot with accel_max drives the world's substep ramp (World.motion at 0.05 s steps): reckoning lands on it."""
    from l2b_nav.sim.scenario import case_rng, circle_crossing
    from l2b_nav.sim.world import World

    cfg = EnvConfig(kinematics=kinematics, accel_max=2.0, num_humans=0, time_step=0.05, v_pref=1.0,
                    **({"omega_max": 2.0, "angular_accel_max": 4.0} if kinematics == "unicycle" else {}))
    world = World(cfg, circle_crossing(cfg, case_rng("val", 0)))
    loop = RateLoop(cfg, 0.25, 1.0)
    start = odom(0, pos=world.robot_pos.copy(), yaw=world.robot_theta)
    cmds = [(1.0, 1.5), (0.2, -1.0)] if kinematics == "unicycle" else [(0.0, 1.0), (0.8, -0.2)]
    for k, cmd in enumerate(cmds):  # each command for 0.25 s: five world substeps
        loop.sent(cmd, 250 * k * MS)
        for _ in range(5):
            world.step(*cmd, False)
    pos, vel, yaw, _ = loop.reckon(start, 500 * MS)
    assert pos == pytest.approx(world.robot_pos, abs=1e-9) and vel == pytest.approx(world.robot_vel, abs=1e-9)
    assert yaw == pytest.approx(world.robot_theta, abs=1e-9)
    # odometry stamped in the middle of the first ramp: the reckoning ramps on from there
    mid = World(cfg, circle_crossing(cfg, case_rng("val", 0)))
    mid.step(*cmds[0], False)
    mid.step(*cmds[0], False)
    halfway = odom(100, pos=mid.robot_pos.copy(), vel=mid.robot_vel.copy(), yaw=mid.robot_theta,
                   omega=mid.robot_omega if kinematics == "unicycle" else 0.0)
    pos, vel, yaw, _ = loop.reckon(halfway, 500 * MS)
    assert pos == pytest.approx(world.robot_pos, abs=1e-9) and vel == pytest.approx(world.robot_vel, abs=1e-9)
    unlimited = RateLoop(cfg.replace(accel_max=0.0, angular_accel_max=0.0), 0.25, 1.0)
    for k, cmd in enumerate(cmds):
        unlimited.sent(cmd, 250 * k * MS)
    assert np.hypot(*(unlimited.reckon(start, 500 * MS)[0] - world.robot_pos)) > 0.03  # the commands as sent: off


def test_an_actuation_delay_decides_for_the_moment_the_command_acts():
    """delay_ns: a command sent at t acts from t + delay; the tick's inputs are those of now + delay."""
    loop = RateLoop(EnvConfig(), 0.25, 1.0)
    loop.delay_ns = 250 * MS
    loop.sent((0.0, 1.0), 0)  # acts from 250 ms
    pos, vel, _, _ = loop.reckon(odom(0, vel=(1.0, 0.0)), 300 * MS)
    assert pos == pytest.approx([0.25, 0.05]) and vel == pytest.approx([0.0, 1.0])
    h = SimpleNamespace(states=np.array([[0.0, 2.0, 0.0, -1.0, 0.3]]), stamp=0, ids=None)
    g = SimpleNamespace(xy=np.array([0.0, 5.0]), start=0)
    inp = loop.peek(h, odom(0, vel=(1.0, 0.0)), g, 50 * MS)  # for 300 ms: 0.3 s of walking and of reckoning
    assert inp.humans[0, :2] == pytest.approx([0.0, 1.7]) and inp.t == pytest.approx(0.3)
    assert inp.robot[:2] == pytest.approx([0.25, 0.05])


def test_history_is_bounded_and_restarts_when_time_goes_back():
    loop = RateLoop(EnvConfig(), 0.25, 1.0)
    for k in range(100):
        loop.sent((1.0, 0.0), k * 250 * MS)
    assert loop.history[-1][0] - loop.history[0][0] <= HISTORY_NS
    loop.sent((0.0, 0.0), 0)
    assert loop.history == [(0, (0.0, 0.0))]
