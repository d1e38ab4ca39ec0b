"""The lookahead's crowd predictor against World.step, and the per-pedestrian response tracker."""
from __future__ import annotations

import numpy as np
import pytest

from l2b_nav.learn.planner import MODELS_DIR, Planner, pad_humans
from l2b_nav.learn.predictor import predict
from l2b_nav.learn.response import ResponseTracker, default_ids
from l2b_nav.sim.actions import action_table
from l2b_nav.sim.config import EnvConfig
from l2b_nav.sim.scenario import Scenario
from l2b_nav.sim.world import World


def moving_world(cfg: EnvConfig) -> World:
    """Robot at the origin heading for (0, 4); pedestrians beyond ORCA's neighbor_dist of each other walking along +x
    with distant goals, one of them 0.9 m ahead of the robot (inside r_b, front half-disc). After one
    step every pedestrian walks at its preferred velocity, which ORCA then keeps: the constant-velocity
    prediction is exact there."""
    starts = np.array([[-0.25, 0.9], [-12.0, -3.0], [12.0, 3.0]])  # more than neighbor_dist apart
    goals = starts + np.array([30.0, 0.0])
    sc = Scenario(np.array([0.0, -0.25]), np.array([0.0, 4.0]), starts, goals, np.full(3, cfg.human_radius))
    w = World(cfg.replace(num_humans=3), sc)
    w.step(0.0, 1.0, False)  # velocities become the preferred ones; robot now at (0, 0)
    np.testing.assert_allclose(w.human_vel, [[1.0, 0.0]] * 3, atol=1e-12)
    return w


@pytest.mark.parametrize("reaction", ["evac", "gaussian", "steer"])
@pytest.mark.parametrize("action", [2, 10, 16])  # +y without beep, +y with beep, stop
def test_one_predicted_step_equals_the_world_where_it_should_be_exact(reaction, action):
    cfg = EnvConfig(reaction=reaction)
    w = moving_world(cfg)
    actions = action_table(True, cfg.v_pref)
    robot, humans = w.robot_state()[None], w.human_states()[None]
    mask = np.ones((1, 3), dtype=bool)
    look = predict(w.cfg, actions, robot, humans, mask, np.array([w.time]))
    vx, vy, beep = actions[action]
    twin = w.clone()
    res = twin.step(vx, vy, beep > 0.5)
    if beep > 0.5:
        assert res.reacted == 1  # the pedestrian ahead, only
    np.testing.assert_allclose(look.humans[0, action, :, 0:2], twin.human_pos, atol=1e-9)
    np.testing.assert_allclose(look.humans[0, action, :, 2:4], twin.human_vel, atol=1e-9)
    np.testing.assert_allclose(look.robot[0, action, 0:2], twin.robot_pos, atol=1e-12)
    assert look.reward[0, action] == pytest.approx(res.reward, abs=1e-9)
    assert bool(look.terminal[0, action]) == (res.outcome in ("success", "collision"))


def test_evac_prediction_is_an_approximation_when_orca_changes_the_velocity():
    """In the world the evac push is added to ORCA's new velocity; the predictor adds it to the current
    one. A pedestrian starting from rest (ORCA accelerates it to its preferred velocity) shows the gap."""
    cfg = EnvConfig(reaction="evac")
    sc = Scenario(np.array([0.0, 0.0]), np.array([0.0, 4.0]), np.array([[0.0, 0.9]]), np.array([[10.0, 0.9]]),
                  np.array([0.3]))
    w = World(cfg.replace(num_humans=1), sc)
    look = predict(w.cfg, action_table(True), w.robot_state()[None], w.human_states()[None],
                   np.ones((1, 1), bool), np.array([0.0]))
    w.step(0.0, 1.0, True)
    gap = np.abs(look.humans[0, 10, 0, 2:4] - w.human_vel[0]).max()
    assert gap == pytest.approx(1.0, abs=1e-6)  # the walk ORCA started, which the predictor cannot know


def test_gain_scales_the_reaction_and_unverified_pedestrians_are_not_trusted():
    cfg = EnvConfig(reaction="evac")
    w = moving_world(cfg)
    actions = action_table(True)
    robot, humans = w.robot_state()[None], w.human_states()[None]
    mask = np.ones((1, 3), bool)
    t = np.array([w.time])
    full = predict(cfg, actions, robot, humans, mask, t)
    none = predict(cfg, actions, robot, humans, mask, t, gain=np.zeros((1, 3)))
    half = predict(cfg, actions, robot, humans, mask, t, gain=np.full((1, 3), 0.5))
    v0 = humans[0, 0, 2:4]
    np.testing.assert_allclose(none.humans[0, 10, 0, 2:4], v0)
    np.testing.assert_allclose(half.humans[0, 10, 0, 2:4] - v0, 0.5 * (full.humans[0, 10, 0, 2:4] - v0))
    # the robot drives at the pedestrian 0.9 m ahead: trusting the beep the step looks safer than not
    trusted = predict(cfg, actions, robot, humans, mask, t, gain=np.ones((1, 3)), verified=np.ones((1, 3), bool))
    unsure = predict(cfg, actions, robot, humans, mask, t, gain=np.ones((1, 3)), verified=np.zeros((1, 3), bool))
    np.testing.assert_array_equal(trusted.reward, full.reward)
    assert unsure.reward[0, 10] <= trusted.reward[0, 10]
    np.testing.assert_array_equal(unsure.reward[0, :8], full.reward[0, :8])  # no beep: nothing to distrust
    np.testing.assert_array_equal(unsure.humans, full.humans)  # the next state keeps the estimate


def tracker_after_one_beep(compliance: float, reaction: str = "evac", pooling: float = 0.0
                           ) -> tuple[ResponseTracker, World]:
    cfg = EnvConfig(reaction=reaction, compliance=compliance)
    w = moving_world(cfg)
    tr = ResponseTracker(cfg, prior=1.0, pooling=pooling)
    ids = np.arange(3)
    tr.observe(w.human_states(), ids)
    robot, humans = w.robot_state(), w.human_states()
    tr.record(robot, humans, ids, 0.0, 1.0, True)
    w.step(0.0, 1.0, True)
    tr.observe(w.human_states(), ids)
    return tr, w


def test_tracker_learns_who_responds():
    heard, _ = tracker_after_one_beep(1.0)
    g, ver = heard.gains(np.arange(3))
    assert ver.tolist() == [True, False, False]  # only the pedestrian the beep reached was observed
    assert g[0] == pytest.approx(1.0, abs=1e-6) and g[1] == g[2] == 1.0
    deaf, _ = tracker_after_one_beep(0.0)
    g, ver = deaf.gains(np.arange(3))
    assert ver[0] and g[0] == pytest.approx(0.2, abs=1e-6)  # prior 1 worth 0.25 observations, observed 0
    deaf.reset()
    g, ver = deaf.gains(np.arange(3))
    assert not ver.any() and (g == 1.0).all()


def test_pooled_tracker_expects_the_crowd_to_answer_as_it_did():
    """With pooling, pedestrians not yet beeped take the crowd's observed response (prior 1 worth one
    observation): one deaf pedestrian halves everyone else's estimate; one who answered keeps it at 1.
    Without pooling they stay at the prior, whatever the others did."""
    deaf, _ = tracker_after_one_beep(0.0, pooling=1.0)
    assert deaf.crowd_prior() == pytest.approx(0.5, abs=1e-6)  # (1 * 1.0 + 0) / (1 + 1)
    g, ver = deaf.gains(np.arange(3))
    assert ver.tolist() == [True, False, False]
    assert g[1] == g[2] == pytest.approx(0.5, abs=1e-6)
    assert g[0] == pytest.approx(0.25 * 0.5 / 1.25, abs=1e-6)  # its own observation on top of the crowd prior
    heard, _ = tracker_after_one_beep(1.0, pooling=1.0)
    g, _ = heard.gains(np.arange(3))
    assert g[1] == g[2] == pytest.approx(1.0, abs=1e-6)
    alone, _ = tracker_after_one_beep(0.0, pooling=0.0)
    assert alone.crowd_prior() == 1.0 and alone.gains(np.arange(3))[0][1] == 1.0
    deaf.reset()
    assert deaf.crowd_prior() == 1.0
    for bad in (-0.5, float("nan"), float("inf"), True, "1"):
        with pytest.raises(ValueError, match="response_pooling=.* is invalid"):
            ResponseTracker(EnvConfig(), pooling=bad)


def test_response_pooling_is_saved_with_the_model(tmp_path):
    from l2b_nav.learn.planner import load_planner

    planner = Planner.untrained("l2b_sarl")
    assert planner.response_pooling == 0.0 and planner.file_signature()["response_pooling"] == 0.0
    planner.response_tracking = True
    planner.response_pooling = 2.0
    assert planner.new_tracker().pooling == 2.0
    back = load_planner("l2b_sarl", model_path=planner.save(tmp_path / "m.pt"))
    assert back.response_pooling == 2.0 and back.new_tracker().pooling == 2.0
    with pytest.raises(ValueError, match="response_pooling=-1.0 is invalid"):
        planner.response_pooling = -1.0
    assert planner.response_pooling == 2.0  # a bad value keeps the old one


def test_tracker_follows_ids_not_rows():
    tr, w = tracker_after_one_beep(0.0)
    g, ver = tr.gains(np.array([2, 0, 1]))
    assert ver.tolist() == [False, True, False] and g[1] == pytest.approx(0.2, abs=1e-6)
    with pytest.raises(ValueError, match="2 ids for 3 pedestrians"):
        default_ids(w.human_states(), [0, 1])


def test_planner_with_tracking_stops_trusting_a_deaf_pedestrian():
    """Same observation, two histories: after a beep that moved nobody the planner's beep actions
    predict no reaction for that pedestrian."""
    planner = Planner.untrained("l2b_sarl")
    planner.response_tracking = True
    tr, w = tracker_after_one_beep(0.0)
    h, m = pad_humans([w.human_states()])
    g, ver = tr.gains(np.arange(3))
    deaf = planner.scores(w.robot_state()[None], h, m, np.array([w.time]), g[None], ver[None])
    trusting = planner.scores(w.robot_state()[None], h, m, np.array([w.time]), np.ones((1, 3)),
                              np.ones((1, 3), bool))
    np.testing.assert_array_equal(deaf[0, :8], trusting[0, :8])
    assert not np.array_equal(deaf[0, 8:16], trusting[0, 8:16])


def test_decide_without_tracking_is_unchanged_by_history():
    planner = Planner.untrained("l2b_sarl")
    w = moving_world(EnvConfig())
    a = planner.decide(w.robot_state(), w.human_states(), w.time)
    planner.decide(w.robot_state(), w.human_states(), w.time)
    assert planner.decide(w.robot_state(), w.human_states(), w.time) == a


def test_response_features_reach_the_value_network():
    """A network with the response features values the same joint state differently when a pedestrian is
    known to ignore beeps; its layout is saved and checked on load."""
    import torch

    from l2b_nav.learn.features import FEATURE_LAYOUT_RESPONSE, HUMAN_DIM, rotate
    from l2b_nav.learn.network import ValueNetwork

    torch.manual_seed(0)
    planner = Planner(ValueNetwork(human_dim=HUMAN_DIM + 2), EnvConfig(), response_tracking=True)
    assert planner.response_feature
    w = moving_world(EnvConfig())
    h, m = pad_humans([w.human_states()])
    robot = w.robot_state()[None]
    unknown = planner.value(robot, h, m)  # default: (prior, not observed)
    np.testing.assert_array_equal(unknown, planner.value(robot, h, m, (np.ones((1, 3)), np.zeros((1, 3), bool))))
    deaf = planner.value(robot, h, m, (np.array([[0.2, 1.0, 1.0]]), np.array([[True, False, False]])))
    assert float(deaf) != float(unknown)
    _, hf = rotate(robot, h, (np.array([[0.2, 1.0, 1.0]]), np.array([[True, False, False]])))
    assert hf.shape[-1] == HUMAN_DIM + 2 and hf[0, 0, -2:].tolist() == [0.2, 1.0]
    assert planner.file_signature()["feature_layout"] == FEATURE_LAYOUT_RESPONSE
    assert planner.file_signature()["network"]["human_dim"] == HUMAN_DIM + 2


def test_response_model_round_trip_and_layout_check(tmp_path):
    import torch

    from l2b_nav.learn.features import HUMAN_DIM
    from l2b_nav.learn.network import ValueNetwork
    from l2b_nav.learn.planner import ModelError, load_planner

    planner = Planner(ValueNetwork(human_dim=HUMAN_DIM + 2), EnvConfig(), response_tracking=True,
                      compliance_prior=0.5, meta={"policy": "l2b_sarl"})
    path = planner.save(tmp_path / "m.pt")
    back = load_planner("l2b_sarl", model_path=path)
    assert back.response_feature and back.response_tracking and back.compliance_prior == 0.5
    blob = torch.load(path, weights_only=True)
    meta = back.meta
    meta["network"] = {k: v for k, v in meta["network"].items() if k != "human_dim"}
    import json

    torch.save({"state_dict": blob["state_dict"], "meta_json": json.dumps(meta)}, tmp_path / "bad.pt")
    with pytest.raises(ModelError, match="feature layout and network input size disagree"):
        load_planner("l2b_sarl", model_path=tmp_path / "bad.pt")


def _random_scene(cfg, rng, b, n):
    """b robots heading for (0, 4), each with n pedestrians around it at random positions and velocities."""
    robot = np.zeros((b, 10))
    robot[:, 0:2] = rng.uniform(-1, 1, (b, 2))
    robot[:, 4], robot[:, 5:7], robot[:, 7], robot[:, 9] = 0.3, [0.0, 4.0], 1.0, cfg.beep_range
    humans = np.zeros((b, n, 5))
    humans[..., 0:2] = robot[:, None, 0:2] + rng.uniform(-1.5, 1.5, (b, n, 2))
    humans[..., 2:4] = rng.uniform(-1, 1, (b, n, 2))
    humans[..., 4] = 0.3
    return robot, humans


def _reaction_per_action(cfg, actions, robot, humans, gain):
    """``react`` on every (robot, action) pair broadcast in full, the long way: (velocities (B, A, N, 2),
    reached (B, A, N))."""
    from l2b_nav.sim import beep as beep_model

    b, a = robot.shape[0], actions.shape[0]
    pos, goal = robot[:, None, 0:2], robot[:, None, 5:7]
    h_pos = np.broadcast_to(humans[:, None, :, 0:2], (b, a, humans.shape[1], 2))
    front = beep_model.front_direction(np.broadcast_to(actions[None, :, :2], (b, a, 2)),
                                       np.broadcast_to(goal - pos, (b, a, 2)))
    return beep_model.react(h_pos, np.broadcast_to(humans[:, None, :, 2:4], h_pos.shape),
                            np.broadcast_to(pos, (b, a, 2)), front, np.broadcast_to(actions[None, :, 2] > 0.5, (b, a)),
                            cfg.beep_range, cfg.reaction, cfg.beep_zone, cfg.escape_speed,
                            None if gain is None else gain[:, None, :])


def _two_pass_d_t(cfg, actions, robot, humans, mask, gain, verified):
    """The predictor's d_t written the long way: every action once as predicted and once with the
    unverified pedestrians ignoring the beep (the definition the shortcut must reproduce)."""
    from l2b_nav.sim.geometry import closest_distance

    b, a = robot.shape[0], actions.shape[0]
    pos = robot[:, None, 0:2]
    v_a = np.broadcast_to(actions[None, :, :2], (b, a, 2))
    h_pos = np.broadcast_to(humans[:, None, :, 0:2], (b, a, humans.shape[1], 2))
    still = np.broadcast_to(humans[:, None, :, 2:4], h_pos.shape)
    reacted, _ = _reaction_per_action(cfg, actions, robot, humans, gain)

    def d(vel):
        centre = closest_distance(h_pos - pos[:, :, None, :], vel - v_a[:, :, None, :], cfg.time_step)
        surface = np.where(mask[:, None, :], centre - humans[:, None, :, 4] - robot[:, None, None, 4], np.inf)
        return surface.min(-1)

    return np.minimum(d(reacted), d(np.where(verified[:, None, :, None], reacted, still)))


@pytest.mark.parametrize("reaction", ["evac", "gaussian", "steer"])
@pytest.mark.parametrize("extra_beep", [False, True])  # True: a beeping action that no silent action moves like
def test_unverified_collision_check_equals_the_two_pass_definition(reaction, extra_beep):
    cfg = EnvConfig(reaction=reaction)
    actions = action_table(True, cfg.v_pref)
    if extra_beep:
        actions = np.concatenate([actions, [[0.3, -0.6, 1.0]]])
    rng = np.random.default_rng(3)
    b, n = 6, 7
    robot, humans = _random_scene(cfg, rng, b, n)
    mask = rng.random((b, n)) < 0.85
    gain = rng.uniform(0.0, 1.0, (b, n))
    verified = rng.random((b, n)) < 0.5
    look = predict(cfg, actions, robot, humans, mask, np.zeros(b), gain=gain, verified=verified)
    expected = _two_pass_d_t(cfg, actions, robot, humans, mask, gain, verified)
    plain = predict(cfg, actions, robot, humans, mask, np.zeros(b), gain=gain)
    # the unverified check can only make steps look closer; it must change some step in this scene
    assert (expected <= _two_pass_d_t(cfg, actions, robot, humans, mask, gain, np.ones((b, n), bool))).all()
    from l2b_nav.sim.reward import reward

    reached = np.sqrt(((robot[:, None, 0:2] + actions[None, :, :2] * cfg.time_step - robot[:, None, 5:7]) ** 2)
                      .sum(-1)) < robot[:, None, 4]
    r_e, r_s = reward(expected, reached, np.broadcast_to(actions[None, :, 2] > 0.5, expected.shape),
                      np.full((b, 1), cfg.time_step), cfg)
    np.testing.assert_allclose(look.reward, r_e + r_s, atol=1e-12)
    np.testing.assert_array_equal(look.terminal, reached | (expected < 0))
    assert not np.allclose(look.reward, plain.reward)


@pytest.mark.parametrize("reaction", ["evac", "gaussian", "steer"])
@pytest.mark.parametrize("with_gain", [False, True])
def test_reaction_computed_once_per_robot_equals_the_reaction_per_action(reaction, with_gain):
    """predict computes the beep's distances once per robot and only the front per action: the predicted
    velocities are bit for bit those of ``react`` on every (robot, action) pair broadcast in full."""
    cfg = EnvConfig(reaction=reaction)
    actions = action_table(True, cfg.v_pref)
    rng = np.random.default_rng(11)
    b, n = 5, 9
    robot, humans = _random_scene(cfg, rng, b, n)
    robot[0, 5:7] = robot[0, 0:2]  # at its goal: the standing action's front has no direction
    gain = rng.uniform(0.0, 1.0, (b, n)) if with_gain else None
    look = predict(cfg, actions, robot, humans, np.ones((b, n), bool), np.zeros(b), gain=gain)
    expected, mask = _reaction_per_action(cfg, actions, robot, humans, gain)
    assert mask.any() and not mask.all()  # the scene has pedestrians reached and not reached
    np.testing.assert_array_equal(look.humans[..., 2:4], expected)


@pytest.mark.parametrize("pooling", [0.0, 1.0])
def test_beep_outcomes_value_is_the_expectation_over_react_and_ignore(pooling):
    """``beep_outcomes``: V(s') of a beep reaching an unverified pedestrian is p V(react) + (1 - p) V(ignore),
    each s' with the response features that outcome would show; silent actions, beeps that reach nobody
    unverified and scenes where everyone is verified keep the plain lookahead."""
    import torch

    from l2b_nav.learn.features import HUMAN_DIM
    from l2b_nav.learn.network import ValueNetwork

    torch.manual_seed(3)
    p0 = 0.6
    planner = Planner(ValueNetwork(human_dim=HUMAN_DIM + 2), EnvConfig(), response_tracking=True,
                      compliance_prior=p0, response_pooling=pooling)
    w = moving_world(EnvConfig())
    h, m = pad_humans([w.human_states()])
    robot, t = w.robot_state()[None], np.array([w.time])
    gain, unverified = np.full((1, 3), p0), np.zeros((1, 3), dtype=bool)
    plain = planner.scores(robot, h, m, t, gain, unverified)
    planner.beep_outcomes = True
    both = planner.scores(robot, h, m, t, gain, unverified)
    silent = planner.actions[:, 2] < 0.5
    # (a decision computes all values in one forward pass, which may round the last bits otherwise)
    np.testing.assert_allclose(both[:, silent], plain[:, silent], rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(both[:, 14], plain[:, 14], rtol=1e-6, atol=1e-9)  # beeping towards -y: nobody ahead
    # the beep moving +y (action 10) reaches pedestrian 0, 0.9 m ahead: the expectation, computed here by hand
    a, k0 = 10, 0.25
    look = predict(planner.env_cfg, planner.actions[[a]], robot, h, m, t, gain, unverified)
    values = []
    for r in (1.0, 0.0):
        branch = predict(planner.env_cfg, planner.actions[[a]], robot, h, m, t, np.full((1, 3), r))
        crowd = (p0 * pooling + r) / (pooling + 1.0) if pooling else p0  # one new observation, none before
        est = np.array([[(k0 * crowd + r) / (k0 + 1.0), crowd, crowd]])
        seen = np.array([[True, False, False]])
        values.append(float(planner.value(branch.robot[:, 0], branch.humans[:, 0], m, (est, seen))[0]))
    expected = look.reward[0, 0] + planner.discount * (p0 * values[0] + (1 - p0) * values[1])
    assert not look.terminal[0, 0]
    assert both[0, a] == pytest.approx(expected, rel=1e-5, abs=1e-6)
    assert both[0, a] != pytest.approx(plain[0, a], rel=1e-5, abs=1e-6)
    # everyone verified: nothing to learn from a beep, the plain lookahead
    verified = np.ones((1, 3), dtype=bool)
    planner.beep_outcomes = False
    plain_known = planner.scores(robot, h, m, t, gain, verified)
    planner.beep_outcomes = True
    np.testing.assert_array_equal(planner.scores(robot, h, m, t, gain, verified), plain_known)


@pytest.mark.parametrize("reaction", ["evac", "gaussian", "steer"])
def test_beep_geometry_reused_for_other_gains_equals_it_computed_afresh(reaction):
    """The lookahead tries several gains on one beep with the geometry ``predict`` computed (``Lookahead.reach``,
    sliced to the beeping actions): the velocities are bit for bit those computed from scratch for those actions."""
    from l2b_nav.learn.predictor import crowd_velocities

    cfg = EnvConfig(reaction=reaction)
    actions = action_table(True, cfg.v_pref)
    rng = np.random.default_rng(5)
    robot, humans = _random_scene(cfg, rng, 4, 7)
    look = predict(cfg, actions, robot, humans, np.ones((4, 7), bool), np.zeros(4), gain=rng.uniform(size=(4, 7)))
    beeping = np.flatnonzero(actions[:, 2] > 0.5)
    reach_mask, d, unit = look.reach
    for gain in (None, np.ones((4, 7)), np.zeros((4, 7)), rng.uniform(size=(4, 7))):
        fresh = crowd_velocities(cfg, actions[beeping], robot, humans, gain)
        reused = crowd_velocities(cfg, actions[beeping], robot, humans, gain, (reach_mask[:, beeping], d, unit))
        np.testing.assert_array_equal(reused, fresh)


def test_beep_outcomes_decision_and_batch_agree():
    """With ``beep_outcomes`` a decision (B = 1) and a batch share one numeric path: each row of a batch scores as
    that world alone, also with padding."""
    import torch

    from l2b_nav.learn.features import HUMAN_DIM
    from l2b_nav.learn.network import ValueNetwork

    torch.manual_seed(4)
    cfg = EnvConfig()
    planner = Planner(ValueNetwork(human_dim=HUMAN_DIM + 2), cfg, response_tracking=True, compliance_prior=0.5,
                      response_pooling=0.1, beep_outcomes=True)
    rng = np.random.default_rng(8)
    robot, humans = _random_scene(cfg, rng, 3, 6)
    robot[:, 0:2] = humans[:, 0, 0:2] + 0.7  # next to a pedestrian: some beeps reach someone unverified
    mask = np.ones((3, 6), bool)
    mask[2, 4:] = False  # a world with two rows of padding
    gain, verified = rng.uniform(size=(3, 6)), rng.uniform(size=(3, 6)) < 0.3
    t = np.array([1.0, 4.0, 8.0])
    batch = planner.scores(robot, humans, mask, t, gain, verified)
    planner.beep_outcomes = False
    assert not np.allclose(planner.scores(robot, humans, mask, t, gain, verified), batch)  # outcomes were scored
    planner.beep_outcomes = True
    for i in range(3):
        n = int(mask[i].sum())
        alone = planner.scores(robot[i:i + 1], humans[i:i + 1, :n], mask[i:i + 1, :n], t[i:i + 1],
                               gain[i:i + 1, :n], verified[i:i + 1, :n])
        np.testing.assert_allclose(alone[0], batch[i], rtol=1e-5, atol=1e-6)


def test_beep_outcomes_saved_in_the_model_and_checked_in_training(tmp_path):
    from l2b_nav.learn.features import HUMAN_DIM
    from l2b_nav.learn.network import ValueNetwork
    from l2b_nav.learn.planner import load_planner
    from l2b_nav.learn.train import TrainConfig

    planner = Planner(ValueNetwork(human_dim=HUMAN_DIM + 2), EnvConfig(), response_tracking=True,
                      beep_outcomes=True, meta={"policy": "l2b_sarl"})
    assert load_planner("l2b_sarl", model_path=planner.save(tmp_path / "m.pt")).beep_outcomes
    old = load_planner("l2b_sarl", model_path=MODELS_DIR / "l2b_sarl_beta0.2_paperworld.pt")
    assert "beep_outcomes" not in old.meta and not old.beep_outcomes  # a model that predates the key: off
    with pytest.raises(ValueError, match="beep_outcomes='yes' is invalid: expected true or false"):
        TrainConfig(beep_outcomes="yes")
