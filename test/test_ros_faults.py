"""crowd_sim with sensing faults (the evaluator's sense.sensor) and a command latency, for `bench ros --faults`."""
from __future__ import annotations

import time

import numpy as np
import pytest

from l2b_nav.ros import conversions as conv
from l2b_nav.ros.params import ParameterError
from l2b_nav.sim.config import EnvConfig
from l2b_nav.sim.scenario import case_rng, circle_crossing
from l2b_nav.sim.world import World

from .ros_util import ros_context, spinner, wait_for
from .test_ros_nodes import FakePolicy, sim_node

FAULTS = {"sensor_range": 3.0, "position_noise": 0.05, "miss_rate": 0.3}


def test_lockstep_humans_are_the_sensors_detections_case_by_case():
    """/humans carries exactly the detections sense.sensor makes offline for the same case (range, misses, noise,
    track ids), x, y, radius and id without vx, vy; the robot standing still."""
    with ros_context() as (ctx, ex):
        sim_node(ctx, ex, num_humans=10, first_case=4, **FAULTS)
        fake = FakePolicy(ctx, ex, auto_reply=(0.0, 0.0, False))
        wait_for(lambda: len(fake.humans) >= 8, 20, spinner(ex), "eight observations")
        cfg = EnvConfig(num_humans=10, **FAULTS)
        world = World(cfg, circle_crossing(cfg, case_rng("test", 4)))
        counts = set()
        for msg in fake.humans[:8]:
            det = conv.cloud_to_detections(msg)
            assert det.vel is None and det.ids is not None and det.radius is not None
            idx, xy, ids = world.sensor.detect(world.time, world.robot_state(), world.human_pos, world.human_radii)
            np.testing.assert_allclose(det.xy, xy, atol=1e-5)  # FLOAT32 on the wire
            assert det.ids.tolist() == ids.tolist()
            np.testing.assert_allclose(det.radius, world.human_radii[idx], atol=1e-6)
            counts.add(len(idx))
            world.step(0.0, 0.0, False)
        assert max(counts) < 10 and len(counts) > 1  # a limited sensor: not everyone, not always the same


def test_ideal_sensor_publishes_the_full_state():
    with ros_context() as (ctx, ex):
        sim_node(ctx, ex, num_humans=3)
        fake = FakePolicy(ctx, ex, auto_reply=(0.0, 0.0, False))
        wait_for(lambda: fake.humans, 20, spinner(ex), "an observation")
        det = conv.cloud_to_detections(fake.humans[0])
        assert det.vel is not None and len(det.xy) == 3


def test_realtime_cmd_latency_applies_commands_late():
    with ros_context() as (ctx, ex):
        sim = sim_node(ctx, ex, num_humans=0, mode="realtime", real_time_factor=1.0, cmd_latency=0.5, cmd_timeout=5.0)
        fake = FakePolicy(ctx, ex)
        spin = spinner(ex)
        wait_for(lambda: len(fake.odom) >= 2, 10, spin, "timer steps")
        fake.reply(0.0, 1.0)
        sent = time.monotonic()
        n0 = len(fake.odom)
        wait_for(lambda: fake.odom[-1].twist.twist.linear.y != 0.0, 10, spin, "the command applied")
        assert time.monotonic() - sent >= 0.5 * 0.95  # not before cmd_latency
        moving = [m for m in fake.odom[n0:] if m.twist.twist.linear.y != 0.0]
        standing = fake.odom[n0:len(fake.odom) - len(moving)]
        assert len(standing) >= 1 and moving[-1].twist.twist.linear.y == pytest.approx(1.0)
        assert sim.world is not None


def test_cmd_latency_needs_realtime():
    with ros_context() as (ctx, ex):
        with pytest.raises(ParameterError, match=r"cmd_latency=0.25 is invalid with mode lockstep"):
            sim_node(ctx, ex, cmd_latency=0.25)
