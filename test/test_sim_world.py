"""World.step: closest-approach collision, timeout, success, command clipping and rejection, robot visibility."""
from __future__ import annotations

import math

import numpy as np
import pytest

from l2b_nav.sim.config import EnvConfig
from l2b_nav.sim.geometry import closest_distance
from l2b_nav.sim.scenario import Scenario
from l2b_nav.sim.world import COLLISION, SUCCESS, TIMEOUT, World


def make_world(cfg: EnvConfig, humans=(), goals=None, robot=(0.0, 0.0), goal=(0.0, 4.0),
               measure_crowd: bool = False) -> World:
    """A world from a hand-made scenario; humans without goals stand still (goal = start)."""
    starts = np.asarray(humans, dtype=float).reshape(-1, 2)
    goals = starts.copy() if goals is None else np.asarray(goals, dtype=float).reshape(-1, 2)
    scenario = Scenario(np.asarray(robot, float), np.asarray(goal, float), starts, goals,
                        np.full(len(starts), cfg.human_radius))
    return World(cfg.replace(num_humans=len(starts)), scenario, measure_crowd=measure_crowd)


def snapshot(w: World):
    return (w.robot_pos.copy(), w.robot_vel.copy(), w.human_pos.copy(), w.human_vel.copy(), w.time,
            w.metrics.steps, [w.crowd._sim.get_agent_position(i).to_tuple() for i in range(w.crowd.n)])


def assert_same(a, b):
    for x, y in zip(a, b):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


# -- geometry ------------------------------------------------------------------------------
def test_closest_distance():
    assert closest_distance(np.array([1.0, 0.5]), np.array([-4.0, 0.0]), 1.0) == pytest.approx(0.5)
    assert closest_distance(np.array([1.0, 0.5]), np.array([-4.0, 0.0]), 0.1) == pytest.approx(math.hypot(0.6, 0.5))
    assert closest_distance(np.array([1.0, 0.0]), np.array([1.0, 0.0]), 1.0) == pytest.approx(1.0)  # moving apart
    assert closest_distance(np.array([1.0, 0.0]), np.zeros(2), 1.0) == pytest.approx(1.0)


def test_closest_distance_matches_dense_sampling_and_broadcasts():
    rng = np.random.default_rng(0)
    p, v = rng.normal(size=(3, 40, 2)), 3 * rng.normal(size=(3, 40, 2))
    got = closest_distance(p, v, 0.25)
    assert got.shape == (3, 40)
    t = np.linspace(0.0, 0.25, 2001)
    dense = np.linalg.norm(p[..., None, :] + v[..., None, :] * t[:, None], axis=-1).min(-1)
    assert np.all(got <= dense + 1e-12) and np.allclose(got, dense, atol=1e-6)


# -- collision -----------------------------------------------------------------------------
def test_collision_caught_when_passing_through_within_one_step_head_on():
    """Robot +y at 1 m/s, human -y at 1 m/s, 0.58 m to the side: 0.5 m relative motion in the step.
    Start and end are 0.63 m apart (no overlap), the closest approach is 0.58 m < 0.6 m."""
    cfg = EnvConfig()
    w = make_world(cfg, [(0.58, 0.25)], goals=[(0.58, -20.0)])
    res = w.step(0.0, 1.0, False)
    start = math.hypot(0.58, 0.25)
    end = np.linalg.norm(w.human_pos[0] - w.robot_pos)
    assert start > 0.6 and end > 0.6  # an end-of-step check would miss it
    np.testing.assert_allclose(w.human_vel[0], [0.0, -1.0], atol=1e-6)
    assert res.outcome == COLLISION
    assert res.d_t == pytest.approx(0.58 - 0.6, abs=1e-6)
    assert res.r_e == pytest.approx(-0.25)
    assert w.done and w.metrics.outcome == COLLISION


def test_collision_caught_for_a_fast_robot_through_a_standing_human():
    cfg = EnvConfig(time_step=2.0, v_pref=1.0)  # the robot moves 2 m in one step, through the human
    w = make_world(cfg, [(0.0, 1.0)])
    res = w.step(0.0, 1.0, False)
    np.testing.assert_allclose(w.robot_pos, [0.0, 2.0])
    assert np.linalg.norm(w.human_pos[0] - w.robot_pos) > 0.6
    assert res.outcome == COLLISION and res.d_t == pytest.approx(-0.6, abs=1e-6)


def test_near_miss_is_not_a_collision_but_discomfort():
    cfg = EnvConfig()
    w = make_world(cfg, [(0.62, 0.25)], goals=[(0.62, -20.0)])
    res = w.step(0.0, 1.0, False)
    assert res.outcome is None and not w.done
    assert res.d_t == pytest.approx(0.02, abs=1e-6)
    assert res.r_e == 0.0
    assert res.r_s == pytest.approx(0.25 * 0.5 * (0.02 - 0.2), abs=1e-6)
    assert res.reward == pytest.approx(res.r_e + res.r_s)
    assert w.metrics.discomfort_steps == 1 and w.metrics.min_separation == pytest.approx(0.02, abs=1e-6)


@pytest.mark.parametrize(("time_step", "factor"), [(0.25, 0.25), (0.1, 0.1)])
def test_reward_terms_in_a_constructed_state(time_step, factor):
    cfg = EnvConfig(time_step=time_step)
    w = make_world(cfg, [(0.0, 0.7)])  # surface distance 0.1 m, robot standing
    res = w.step(0.0, 0.0, False)
    assert res.d_t == pytest.approx(0.1, abs=1e-6)
    assert res.r_s == pytest.approx(factor * 0.5 * (0.1 - 0.2), abs=1e-6)
    w = make_world(cfg, [(0.0, 0.7)])
    res = w.step(0.0, 0.0, True)  # beeping at it: beta branch, on the centre distance 0.7 m
    assert res.r_s == pytest.approx(factor * 0.2 * (0.7 - 1.0), abs=1e-6)
    w = make_world(cfg, [(0.0, -1.7)])  # 1.1 m away and behind: beeping costs nothing in Eq. (7)
    res = w.step(0.0, 0.0, True)
    assert res.d_t == pytest.approx(1.1, abs=1e-6) and res.r_s == 0.0 and res.reacted == 0


def test_no_humans_means_infinite_distance():
    w = make_world(EnvConfig(), measure_crowd=True)
    res = w.step(0.0, 1.0, True)
    assert res.d_t == math.inf and res.r_s == 0.0 and res.reacted == 0 and res.human_overlaps == 0


# -- timeout and success -------------------------------------------------------------------
@pytest.mark.parametrize("humans", [(), [(10.0, 10.0), (-10.0, 9.0)]])
def test_timeout_at_25_s(humans):
    w = make_world(EnvConfig(), humans, robot=(0.0, -4.0))
    for k in range(99):
        res = w.step(0.0, 0.0, False)
        assert res.outcome is None, k
    res = w.step(0.0, 0.0, False)
    assert res.outcome == TIMEOUT and w.time == 25.0 and w.metrics.steps == 100
    assert res.r_e == 0.0 and res.r_s == 0.0
    assert w.metrics.outcome == TIMEOUT and w.metrics.time == 25.0 and w.metrics.path_length == 0.0
    with pytest.raises(RuntimeError):
        w.step(0.0, 0.0, False)


def test_timeout_with_a_time_step_that_is_not_a_binary_fraction():
    w = make_world(EnvConfig(time_step=0.1), robot=(0.0, -4.0))
    steps = 0
    while not w.done:
        res = w.step(0.0, 0.0, False)
        steps += 1
    assert res.outcome == TIMEOUT and steps == 250 and w.time == pytest.approx(25.0)


def test_success_straight_to_the_goal():
    w = make_world(EnvConfig(), robot=(0.0, -4.0), goal=(0.0, 4.0))
    for _ in range(30):
        assert w.step(0.0, 1.0, False).outcome is None
    res = w.step(0.0, 1.0, False)  # 7.75 m travelled: 0.25 m from the goal < robot radius 0.3 m
    assert res.outcome == SUCCESS and w.time == 7.75
    assert res.r_e == pytest.approx(1.0 - 0.1 * 7.75 / 25.0)
    assert w.metrics.path_length == pytest.approx(7.75) and w.metrics.outcome == SUCCESS


# -- robot command -------------------------------------------------------------------------
def test_speed_is_clipped_to_v_pref_and_set_instantly():
    w = make_world(EnvConfig(v_pref=1.0), robot=(0.0, -4.0))
    w.step(3.0, 4.0, False)
    np.testing.assert_allclose(w.robot_vel, [0.6, 0.8])
    np.testing.assert_allclose(w.robot_pos, [0.15, -3.8])
    w.step(0.2, -0.1, False)  # below v_pref: unchanged
    np.testing.assert_allclose(w.robot_vel, [0.2, -0.1])


@pytest.mark.parametrize(("vx", "vy"), [(math.nan, 0.0), (0.0, math.nan), (math.inf, 0.0), (0.0, -math.inf),
                                        (np.float32("nan"), 0.0)])
def test_non_finite_command_is_rejected_and_the_crowd_is_untouched(vx, vy):
    w = make_world(EnvConfig(), [(1.0, 2.0), (-1.0, 1.0)], goals=[(-1.0, -2.0), (1.0, -1.0)], robot=(0.0, -4.0))
    w.step(0.0, 1.0, True)
    before = snapshot(w)
    with pytest.raises(ValueError, match="finite"):
        w.step(vx, vy, True)
    assert_same(before, snapshot(w))
    w.step(0.0, 1.0, False)  # still usable
    assert w.metrics.steps == 2 and np.isfinite(w.human_pos).all()


def test_metrics_count_beeps_and_steps():
    w = make_world(EnvConfig(), [(3.0, 3.0)], robot=(0.0, -4.0))
    for k in range(6):
        w.step(1.0, 0.0, k % 2 == 0)
    m = w.metrics
    assert m.steps == 6 and m.beeps == 3 and m.time == 1.5 and m.path_length == pytest.approx(1.5)
    assert m.ret == pytest.approx(0.0) and m.discomfort_steps == 0


def test_record_keeps_the_trajectory():
    cfg = EnvConfig(num_humans=2)
    scenario = Scenario(np.array([0.0, -4.0]), np.array([0.0, 4.0]), np.array([[3.0, 0.0], [-3.0, 0.0]]),
                        np.array([[-3.0, 0.0], [3.0, 0.0]]), np.full(2, 0.3))
    w = World(cfg, scenario, record=True)
    w.step(0.0, 1.0, True)
    w.step(0.0, 1.0, False)
    traj = w.metrics.trajectory
    assert len(traj) == 3 and [t for t, *_ in traj] == [0.0, 0.25, 0.5] and [b for *_, b in traj] == [False, True,
                                                                                                         False]
    np.testing.assert_allclose(traj[2][1], [0.0, -3.5])


# -- robot visibility ----------------------------------------------------------------------
def _walk_at_standing_robot(visible: bool):
    cfg = EnvConfig(robot_visible=visible)
    w = make_world(cfg, [(0.05, 2.0)], goals=[(0.05, -3.0)], robot=(0.0, 0.0), goal=(0.0, -4.0))
    dmin, swerve = math.inf, 0.0
    for _ in range(24):
        res = w.step(0.0, 0.0, False)
        dmin = min(dmin, res.d_t)
        swerve = max(swerve, abs(w.human_pos[0, 0] - 0.05))
        if w.done:
            break
    return w, dmin, swerve


def test_invisible_robot_is_walked_into():
    w, dmin, swerve = _walk_at_standing_robot(False)
    assert w.metrics.outcome == COLLISION and dmin < 0 and swerve < 1e-6


def test_visible_robot_is_avoided():
    w, dmin, swerve = _walk_at_standing_robot(True)
    assert w.metrics.outcome != COLLISION and dmin > -0.01
    assert swerve > 0.3 and w.human_pos[0, 1] < -1.0  # it went around the robot and on to its goal
    assert w.crowd.n == 1  # the robot is an extra ORCA agent, not a human


def test_the_crowds_cost_is_measured_only_when_asked():
    """Training worlds leave the per-step overlaps and arrivals out; crowd_delay then refuses to guess."""
    from l2b_nav.sim.crowd_cost import crowd_delay

    plain, measured = (make_world(EnvConfig(), [(1.0, 1.0), (-1.0, 1.0)], measure_crowd=m) for m in (False, True))
    a, b = plain.step(0.0, 1.0, False), measured.step(0.0, 1.0, False)
    assert a.human_overlaps is None and plain.metrics.human_overlaps is None
    assert b.human_overlaps == 0 and measured.metrics.human_overlaps == 0
    assert np.isnan(plain.human_arrival).all() and measured.human_arrival.tolist() == [0.25, 0.25]  # standing at goal
    assert (a.reward, a.d_t) == (b.reward, b.d_t)
    np.testing.assert_array_equal(plain.human_pos, measured.human_pos)
    with pytest.raises(ValueError, match="measure_crowd=True"):
        crowd_delay(plain)
