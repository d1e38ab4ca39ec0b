"""Worlds in which a beep may fail: compliance draws, the steer reaction, and the crowd's cost."""
from __future__ import annotations

import numpy as np
import pytest

from l2b_nav.sim.config import EnvConfig
from l2b_nav.sim.crowd_cost import crowd_delay
from l2b_nav.sim.scenario import Scenario, case_rng, circle_crossing
from l2b_nav.sim.world import World, responsive_set


def make_world(cfg: EnvConfig, humans, goals=None, robot=(0.0, 0.0), goal=(0.0, 4.0), u=None) -> World:
    starts = np.asarray(humans, dtype=float).reshape(-1, 2)
    goals = starts.copy() if goals is None else np.asarray(goals, dtype=float).reshape(-1, 2)
    scenario = Scenario(np.asarray(robot, float), np.asarray(goal, float), starts, goals,
                        np.full(len(starts), cfg.human_radius), None if u is None else np.asarray(u, float))
    return World(cfg.replace(num_humans=len(starts)), scenario, measure_crowd=True)


# -- compliance draws -----------------------------------------------------------------------
@pytest.mark.parametrize("n", [5, 20])
def test_layout_is_the_same_for_every_compliance_and_draws_are_reproducible(n):
    layouts = [circle_crossing(EnvConfig(num_humans=n, compliance=c), case_rng("test", 7)) for c in (0.0, 0.5, 1.0)]
    for sc in layouts[1:]:
        np.testing.assert_array_equal(sc.human_starts, layouts[0].human_starts)
        np.testing.assert_array_equal(sc.human_goals, layouts[0].human_goals)
        np.testing.assert_array_equal(sc.compliance_u, layouts[0].compliance_u)
    # the draws do not consume the layout's stream: the layout equals one drawn without them
    again = circle_crossing(EnvConfig(num_humans=n), case_rng("test", 7))
    np.testing.assert_array_equal(again.compliance_u, layouts[0].compliance_u)
    other = circle_crossing(EnvConfig(num_humans=n), case_rng("test", 8))
    assert not np.array_equal(other.compliance_u, layouts[0].compliance_u)


def test_responsive_sets_are_nested_and_match_the_rate():
    sets = {}
    for c in (0.0, 0.25, 0.5, 1.0):
        sets[c] = np.concatenate([responsive_set(circle_crossing(EnvConfig(num_humans=20), case_rng("val", k)), c)
                                  for k in range(50)])
    assert not sets[0.0].any() and sets[1.0].all()
    assert (sets[0.25] <= sets[0.5]).all()  # everyone responsive at 0.25 is responsive at 0.5
    assert 0.4 < sets[0.5].mean() < 0.6 and 0.15 < sets[0.25].mean() < 0.35


def test_same_case_same_compliance_same_responsive_set_in_the_world():
    cfg = EnvConfig(num_humans=10, compliance=0.5)
    a = World(cfg, circle_crossing(cfg, case_rng("test", 3)))
    b = World(cfg, circle_crossing(cfg, case_rng("test", 3)))
    np.testing.assert_array_equal(a.crowd.responsive, b.crowd.responsive)
    np.testing.assert_array_equal(a.crowd.responsive, a.scenario.compliance_u < 0.5)


def test_unresponsive_pedestrian_ignores_the_beep():
    cfg = EnvConfig(compliance=0.5)
    heard = make_world(cfg, [[0.0, 0.6]], u=[0.2])  # u < compliance: reacts
    deaf = make_world(cfg, [[0.0, 0.6]], u=[0.9])
    assert heard.step(0.0, 0.0, True).reacted == 1
    assert deaf.step(0.0, 0.0, True).reacted == 0
    np.testing.assert_array_equal(deaf.human_pos, [[0.0, 0.6]])
    assert heard.metrics.reactions == 1 and deaf.metrics.reactions == 0


def scripted(world: World, beep: bool, steps: int = 30):
    """Drive straight at the goal (0, 4), beeping or not; returns the crowd's positions per step."""
    out = []
    for _ in range(steps):
        if world.done:
            break
        world.step(0.0, 1.0, beep)
        out.append(world.human_pos.copy())
    return out


@pytest.mark.parametrize("reaction", ["evac", "gaussian", "steer"])
def test_compliance_zero_makes_beeps_change_nothing(reaction):
    cfg = EnvConfig(num_humans=10, compliance=0.0, reaction=reaction, robot_visible=False)
    sc = circle_crossing(cfg, case_rng("test", 11))
    beeping, silent = World(cfg, sc, measure_crowd=True), World(cfg, sc, measure_crowd=True)
    a, b = scripted(beeping, True), scripted(silent, False)
    assert beeping.metrics.beeps > 0 and beeping.metrics.reactions == 0
    assert len(a) == len(b)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)
    # the same case in a compliant world does change
    loud = World(cfg.replace(compliance=1.0), sc, measure_crowd=True)
    c = scripted(loud, True)
    assert loud.metrics.reactions > 0 and not all(np.array_equal(x, y) for x, y in zip(c, b))


# -- steer ----------------------------------------------------------------------------------
def two_abreast(reaction: str) -> World:
    """Two pedestrians side by side in front of the robot, both beeped: the push drives the left one
    (straight ahead of the robot) into its neighbour."""
    cfg = EnvConfig(reaction=reaction, beep_zone="full", beep_range=1.2)
    return make_world(cfg, [[0.0, 0.7], [0.45, 1.25]], robot=(0.0, 0.0))


def test_steer_caps_speed_and_keeps_pedestrians_apart():
    evac, steer = two_abreast("evac"), two_abreast("steer")
    for _ in range(3):
        evac.step(0.0, 0.0, True)
        res = steer.step(0.0, 0.0, True)
        assert res.reacted >= 1
        speeds = np.linalg.norm(steer.human_vel, axis=1)
        assert speeds.max() <= steer.cfg.escape_speed + 1e-9
        assert res.human_overlaps == 0
    assert evac.metrics.human_overlaps > 0  # the unclipped push goes through the neighbour
    assert steer.metrics.human_overlaps == 0
    # the speed cap is only for the beeped step: ORCA's max speed is back to human_v_pref
    steer.step(0.0, 0.0, False)
    assert np.linalg.norm(steer.human_vel, axis=1).max() <= steer.cfg.human_v_pref + 1e-9


def test_steer_cap_binds_for_a_lone_pedestrian():
    cfg = EnvConfig(reaction="steer", escape_speed=0.5)
    w = make_world(cfg, [[0.0, 0.6]], goals=[[0.0, 5.0]])
    w.step(0.0, 0.0, True)
    assert np.linalg.norm(w.human_vel[0]) == pytest.approx(0.5, abs=1e-6)


# -- crowd delay ----------------------------------------------------------------------------
def test_crowd_delay_is_zero_without_beeps():
    cfg = EnvConfig(num_humans=10)
    w = World(cfg, circle_crossing(cfg, case_rng("test", 5)), measure_crowd=True)
    scripted(w, False, steps=200)
    assert w.done and w.metrics.beeps == 0
    assert crowd_delay(w) == 0.0


def test_crowd_delay_is_positive_when_a_beep_pushes_someone_off_their_line():
    cfg = EnvConfig(beep_range=1.5, time_limit=3.0)
    # a pedestrian walking towards the standing robot's front; its beeps push it back, against its way
    start, goal = [[0.7, 1.0]], [[0.7, -4.0]]
    w = make_world(cfg, start, goals=goal)
    for _ in range(3):
        w.step(0.0, 0.0, True)
    assert w.metrics.reactions == 3
    while not w.done:
        w.step(0.0, 0.0, False)
    assert crowd_delay(w) >= 0.5  # three pushes of up to 0.25 m against a 1 m/s walk
    silent = make_world(cfg, start, goals=goal)
    while not silent.done:
        silent.step(0.0, 0.0, False)
    assert crowd_delay(silent) == 0.0


def test_crowd_delay_caps_a_pedestrian_that_never_arrives():
    cfg = EnvConfig(time_limit=1.0)
    w = make_world(cfg, [[0.0, 0.6]], goals=[[0.0, 20.0]])  # 19.4 m away: not there by the 2 s cap
    while not w.done:
        w.step(0.0, 0.0, False)
    assert crowd_delay(w) == 0.0 and crowd_delay(w, cap=1.5) == 0.0
    assert np.isnan(w.human_arrival).all()


# -- bad values -----------------------------------------------------------------------------
@pytest.mark.parametrize(("change", "word"), [({"compliance": 1.5}, "compliance=1.5"),
                                              ({"compliance": -0.1}, "compliance=-0.1"),
                                              ({"escape_speed": 0.0}, "escape_speed=0.0"),
                                              ({"reaction": "shout"}, "reaction='shout'")])
def test_bad_values_name_the_value(change, word):
    with pytest.raises(ValueError) as exc:
        EnvConfig(**change)
    msg = str(exc.value)
    assert word in msg and "\n" not in msg


def test_gaussian_reaction_spares_unresponsive_pedestrians():
    cfg = EnvConfig(reaction="gaussian", beep_zone="full", compliance=0.5)
    w = make_world(cfg, [[0.0, 0.6], [0.6, 0.0]], u=[0.1, 0.9])  # both within r_b; only the first responds
    res = w.step(0.0, 0.0, True)
    assert res.reacted == 1
    assert np.linalg.norm(w.human_vel[0]) > 0.0  # fled
    np.testing.assert_array_equal(w.human_vel[1], [0.0, 0.0])  # stands still at its goal, as without a beep


def test_clone_keeps_its_own_arrival_times():
    cfg = EnvConfig()
    w = make_world(cfg, [[0.0, 0.6]], goals=[[0.0, 0.8]])
    twin = w.clone()
    twin.step(0.0, 0.0, False)
    assert not np.isnan(twin.human_arrival).any() and np.isnan(w.human_arrival).all()


def test_crowd_delay_counts_the_cap_for_a_pushed_pedestrian():
    cfg = EnvConfig(beep_range=1.5, time_limit=1.0)
    start, goal = [[0.7, 1.0]], [[0.7, -1.0]]
    w = make_world(cfg, start, goals=goal)
    for _ in range(4):  # pushed back for the whole episode
        w.step(0.0, 0.0, True)
    # the undisturbed walk of 2 m takes ~2 s; with a cap of 2 s the pushed one has not arrived: delay = cap - arrival
    undisturbed = crowd_delay(make_world(cfg, start, goals=goal), cap=10.0)
    assert undisturbed == 0.0
    assert crowd_delay(w, cap=2.25) == pytest.approx(2.25 - 2.0, abs=0.26)
