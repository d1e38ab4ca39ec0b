"""Beep reaction (paper Eq. 8-9, Fig. 3): Gamma, the front half-disc, and its effect on the ORCA crowd."""
from __future__ import annotations

import math

import numpy as np
import pytest

from l2b_nav.sim import beep as bm
from l2b_nav.sim.config import EnvConfig
from l2b_nav.sim.scenario import Scenario
from l2b_nav.sim.world import World

INV_SQRT_2PI = 1.0 / math.sqrt(2.0 * math.pi)


def make_world(cfg: EnvConfig, humans, goals=None, robot=(0.0, 0.0), goal=(0.0, 4.0)) -> World:
    """A world from a hand-made scenario; humans without goals stand still (goal = start)."""
    starts = np.asarray(humans, dtype=float).reshape(-1, 2)
    goals = starts.copy() if goals is None else np.asarray(goals, dtype=float).reshape(-1, 2)
    scenario = Scenario(np.asarray(robot, float), np.asarray(goal, float), starts, goals,
                        np.full(len(starts), cfg.human_radius))
    return World(cfg.replace(num_humans=len(starts)), scenario, measure_crowd=True)


# -- Gamma (Eq. 8) -------------------------------------------------------------------------
@pytest.mark.parametrize(("d", "expected"), [(0.0, INV_SQRT_2PI), (0.5, INV_SQRT_2PI * math.exp(-0.125)),
                                             (1.0, 0.0), (1.0001, 0.0), (3.0, 0.0)])
def test_gamma_values_at_r_b_1(d, expected):
    assert float(bm.gaussian_influence(d, 1.0)) == pytest.approx(expected, rel=1e-12, abs=0.0)


def test_gamma_just_inside_r_b_is_the_density():
    assert float(bm.gaussian_influence(0.999, 1.0)) == pytest.approx(INV_SQRT_2PI * math.exp(-0.999 ** 2 / 2))
    assert float(bm.gaussian_influence(0.5, 1.0)) == pytest.approx(0.3520653267642995, rel=1e-12)


def test_gamma_scales_with_r_b_and_broadcasts():
    g = bm.gaussian_influence(np.array([[0.0, 1.0], [1.5, 2.0]]), 2.0)
    np.testing.assert_allclose(g, [[INV_SQRT_2PI / 2, INV_SQRT_2PI / 2 * math.exp(-1 / 8)],
                                   [INV_SQRT_2PI / 2 * math.exp(-2.25 / 8), 0.0]])


# -- who is affected (Fig. 3) --------------------------------------------------------------
def test_front_direction_is_velocity_or_towards_goal():
    np.testing.assert_allclose(bm.front_direction([0.5, 0.0], [0.0, 8.0]), [1.0, 0.0])
    np.testing.assert_allclose(bm.front_direction([0.0, 0.0], [0.0, 8.0]), [0.0, 1.0])
    np.testing.assert_allclose(bm.front_direction([0.0, 0.0], [-3.0, 4.0]), [-0.6, 0.8])


def test_affected_is_the_front_half_disc():
    humans = np.array([[0.0, 0.5], [0.0, -0.5], [0.0, 1.2], [0.7, 0.1], [0.7, -0.1], [0.3, 0.0]])
    mask, d, unit = bm.affected(humans, np.zeros(2), np.array([0.0, 1.0]), 1.0, "front")
    assert mask.tolist() == [True, False, False, True, False, False]  # (0.3, 0): on the boundary line
    np.testing.assert_allclose(d[:3], [0.5, 0.5, 1.2])
    np.testing.assert_allclose(unit[0], [0.0, 1.0])
    full, _, _ = bm.affected(humans, np.zeros(2), np.array([0.0, 1.0]), 1.0, "full")
    assert full.tolist() == [True, True, False, True, True, True]


@pytest.mark.parametrize("reaction", ["gaussian", "evac"])
def test_react_changes_only_affected_humans(reaction):
    humans = np.array([[0.0, 0.5], [0.0, -0.5], [1.5, 0.0]])  # front, behind, out of range
    vel = np.array([[0.3, -0.2], [0.1, 0.1], [-1.0, 0.0]])
    new, mask = bm.react(humans, vel, np.zeros(2), np.array([0.0, 1.0]), True, 1.0, reaction, "front")
    assert mask.tolist() == [True, False, False]
    if reaction == "gaussian":  # Eq. (9): v <- Gamma * unit away from the robot
        np.testing.assert_allclose(new[0], [0.0, INV_SQRT_2PI * math.exp(-0.125)])
    else:  # ERVO push: v + unit
        np.testing.assert_allclose(new[0], [0.3, 0.8])
    np.testing.assert_array_equal(new[1:], vel[1:])
    silent, mask = bm.react(humans, vel, np.zeros(2), np.array([0.0, 1.0]), False, 1.0, reaction, "front")
    assert not mask.any()
    np.testing.assert_array_equal(silent, vel)


def test_react_broadcasts_over_a_batch_of_robot_positions():
    humans = np.broadcast_to(np.array([[0.0, 0.5]]), (2, 1, 2))
    robot = np.array([[0.0, 0.0], [0.0, 1.0]])  # the human is in front of the first, behind the second
    front = np.array([[0.0, 1.0], [0.0, 1.0]])
    new, mask = bm.react(humans, np.zeros((2, 1, 2)), robot, front, np.array([True, True]), 1.0,
                         "gaussian", "front")
    assert mask.tolist() == [[True], [False]]
    assert new[0, 0, 1] > 0 and np.all(new[1] == 0)


# -- the beep in the simulated crowd -------------------------------------------------------
FRONT, BEHIND = (0.0, 0.8), (0.0, -0.8)


@pytest.mark.parametrize("reaction", ["gaussian", "evac"])
def test_beep_pushes_the_pedestrian_in_front_away_and_leaves_the_one_behind(reaction):
    cfg = EnvConfig(reaction=reaction)
    w = make_world(cfg, [FRONT, BEHIND])  # the robot stands still: front = towards its goal (+y)
    res = w.step(0.0, 0.0, True)
    assert res.beep and res.reacted == 1
    front, behind = w.human_pos
    assert front[1] > FRONT[1] + 0.05 and abs(front[0]) < 1e-6  # pushed straight away from the robot
    np.testing.assert_allclose(behind, BEHIND, atol=1e-6)  # not reacting, standing at its goal
    speed = INV_SQRT_2PI * math.exp(-0.8 ** 2 / 2) if reaction == "gaussian" else 1.0
    np.testing.assert_allclose(w.human_vel[0], [0.0, speed], atol=1e-4)
    np.testing.assert_allclose(front[1] - FRONT[1], speed * cfg.time_step, atol=1e-4)
    # beeping with someone 0.2 m (surface) = 0.8 m (centre) away costs beta (d - r_b) dt, with the
    # the centre distance
    assert res.d_t == pytest.approx(0.2, abs=1e-9)
    assert res.r_s == pytest.approx(0.25 * 0.2 * (0.8 - 1.0))


@pytest.mark.parametrize("reaction", ["gaussian", "evac"])
def test_no_beep_no_reaction(reaction):
    w = make_world(EnvConfig(reaction=reaction), [FRONT, BEHIND])
    res = w.step(0.0, 0.0, False)
    assert not res.beep and res.reacted == 0
    np.testing.assert_allclose(w.human_pos, [FRONT, BEHIND], atol=1e-6)
    assert res.r_s == 0.0  # 0.2 m is not inside d_disc (strict <)


@pytest.mark.parametrize("reaction", ["gaussian", "evac"])
def test_full_zone_pushes_the_one_behind_too(reaction):
    w = make_world(EnvConfig(reaction=reaction, beep_zone="full"), [FRONT, BEHIND])
    res = w.step(0.0, 0.0, True)
    assert res.reacted == 2
    assert w.human_pos[0, 1] > FRONT[1] + 0.05 and w.human_pos[1, 1] < BEHIND[1] - 0.05


@pytest.mark.parametrize("reaction", ["gaussian", "evac"])
def test_front_follows_the_robot_velocity(reaction):
    ahead, side_back, behind, far = (0.9, 0.3), (-0.1, 0.9), (-0.9, 0.3), (-1.3, -0.5)
    w = make_world(EnvConfig(reaction=reaction), [ahead, side_back, behind, far])
    res = w.step(1.0, 0.0, True)  # moving +x: the goal direction (+y) no longer counts
    assert res.reacted == 1
    moved = np.linalg.norm(w.human_pos - np.array([ahead, side_back, behind, far]), axis=1)
    assert moved[0] > 0.05 and np.all(moved[1:] < 1e-6)
    away = w.human_pos[0] - np.array(ahead)
    np.testing.assert_allclose(away / np.linalg.norm(away), np.array(ahead) / np.linalg.norm(ahead), atol=1e-4)


def test_beep_ignored_without_the_beep_action_set():
    w = make_world(EnvConfig(beep=False), [FRONT])
    res = w.step(0.0, 0.0, True)
    assert not res.beep and res.reacted == 0 and w.metrics.beeps == 0
    np.testing.assert_allclose(w.human_pos, [FRONT], atol=1e-6)


def test_gaussian_escape_goes_through_orca_but_evac_push_does_not():
    """`gaussian`: the Eq. (9) escape velocity is the ORCA preferred velocity, so a pushed human does
    not walk into the neighbour right behind it. `evac`: the unit push is added after ORCA, unclipped,
    so it can (and here does) push the human into its neighbour; the overlap is counted in the result."""
    ahead, neighbour = (0.0, 0.8), (0.0, 1.45)  # 0.05 m between their bodies
    w = make_world(EnvConfig(reaction="gaussian"), [ahead, neighbour])
    for _ in range(4):
        res = w.step(0.0, 0.0, True)
        assert res.reacted == 1 and res.human_overlaps == 0
        assert np.linalg.norm(w.human_pos[0] - w.human_pos[1]) >= 0.6 - 1e-6
    assert w.metrics.human_overlaps == 0
    w = make_world(EnvConfig(reaction="evac"), [ahead, neighbour])
    res = w.step(0.0, 0.0, True)
    assert res.reacted == 1 and res.human_overlaps == 1 and w.metrics.human_overlaps == 1
    assert np.linalg.norm(w.human_pos[0] - w.human_pos[1]) < 0.6


@pytest.mark.parametrize("zone", ["front", "full"])
def test_the_crowds_beep_geometry_is_affecteds_bit_for_bit(zone):
    """Crowd._reached and escape_units (one robot, fewer array operations) give beep.affected's mask and units."""
    from l2b_nav.sim.crowd import escape_units

    rng = np.random.default_rng(3)
    cfg = EnvConfig(beep_zone=zone)
    for _ in range(300):
        n = int(rng.integers(1, 30))
        w = make_world(cfg, rng.uniform(-1.5, 1.5, (n, 2)))
        robot, front = rng.uniform(-0.5, 0.5, 2), bm.front_direction(rng.normal(size=2), np.zeros(2))
        w.crowd.positions[0] = robot  # a pedestrian on the robot's centre: no escape direction
        mask, rel, d = w.crowd._reached(robot, front)
        want_mask, _, want_unit = bm.affected(w.crowd.positions, robot, front, cfg.beep_range, zone)
        np.testing.assert_array_equal(mask, want_mask)
        np.testing.assert_array_equal(escape_units(rel, d, mask), np.where(mask[:, None], want_unit, 0.0))
