"""Lookahead planner: one batched forward pass, beeps when only a beep clears the path."""
import numpy as np
import pytest
import torch
from torch import nn

from l2b_nav.learn.planner import Planner
from l2b_nav.sim.config import EnvConfig


class CrowdingValue(nn.Module):
    """A hand-made value function: near the goal is good, humans within 1.2 m are bad."""

    def __init__(self):
        super().__init__()
        self.calls = 0

    def forward(self, self_f, human_f, mask):
        self.calls += 1
        crowding = (torch.clamp(1.2 - human_f[..., 5], min=0.0) * mask).sum(1)
        return 1.0 - self_f[:, 0] - 2.0 * crowding

    def eval(self):
        return self


def _blocked_scene():
    robot = np.array([0.0, 0.0, 0.0, 0.0, 0.3, 0.0, 4.0, 1.0, 0.0, 1.0])
    humans = np.array([[0.0, 0.95, 0.0, 0.0, 0.3]])  # standing right in front (within r_b), on the way to the goal
    return robot, humans


def _planner(beep, beta=0.2):
    cfg = EnvConfig(beep=beep, beta=beta, reaction="evac")
    return Planner(CrowdingValue(), cfg)


def test_scores_all_17_actions_in_one_forward_pass():
    p = _planner(True)
    robot, humans = _blocked_scene()
    scores = p.scores(np.repeat(robot[None], 4, 0), np.repeat(humans[None], 4, 0), np.ones((4, 1), bool),
                      np.zeros(4))
    assert scores.shape == (4, 17)
    assert p.net.calls == 1


def test_beeps_when_only_a_beep_clears_the_path():
    robot, humans = _blocked_scene()
    d = _planner(True).decide(robot, humans, 0.0)
    assert d.beep and 8 <= d.action <= 15
    assert d.vy > 0  # and keeps heading for the goal


def test_sarl_cannot_beep_and_high_beta_stops_beeping():
    robot, humans = _blocked_scene()
    d = _planner(False).decide(robot, humans, 0.0)
    assert not d.beep and d.action <= 8
    assert not _planner(True, beta=10.0).decide(robot, humans, 0.0).beep


def test_beep_does_not_help_when_the_human_is_behind():
    robot, humans = _blocked_scene()
    humans = humans.copy()
    humans[0, 1] = -0.95  # behind: the beep reaches nobody in the front half-disc, only costs
    assert not _planner(True).decide(robot, humans, 0.0).beep


def test_decide_rejects_non_finite_observations():
    robot, humans = _blocked_scene()
    humans = humans.copy()
    humans[0, 0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        _planner(True).decide(robot, humans, 0.0)


def test_epsilon_greedy_explores_only_when_asked():
    p = _planner(True)
    robot, humans = _blocked_scene()
    r, h, m = np.repeat(robot[None], 200, 0), np.repeat(humans[None], 200, 0), np.ones((200, 1), bool)
    greedy = p.act_batch(r, h, m, np.zeros(200))
    assert len(set(greedy.tolist())) == 1
    explored = p.act_batch(r, h, m, np.zeros(200), epsilon=0.5, rng=np.random.default_rng(0))
    assert len(set(explored.tolist())) > 5


def test_the_beep_term_penalises_only_within_reach():
    from l2b_nav.sim.reward import reward_scalar, reward_social

    center = EnvConfig(beta=0.2)
    # closest surface gap 0.6 m = centre distance 1.2 m: beyond the reach of the beep (r_b = 1 m)
    assert reward_social(0.6, True, center) == pytest.approx(0.0)
    # surface gap 0.2 m = centre 0.8 m: inside the reach, beta (0.8 - 1.0) dt with centre distance
    assert reward_social(0.2, True, center) == pytest.approx(0.25 * 0.2 * (0.8 - 1.0))
    assert reward_scalar(0.2, False, True, 1.0, center)[1] == pytest.approx(float(reward_social(0.2, True, center)))


class ConstantValue(nn.Module):
    """V = 1 everywhere: a time-blind value that overestimates what is left late in an episode."""

    def forward(self, self_f, human_f, mask):
        return torch.ones(self_f.shape[0])

    def eval(self):
        return self


def test_value_bound_makes_a_time_blind_value_reach_the_goal():
    """Late in an episode, 0.4 m from the goal with nobody near: without the bound every action that
    stays out (0 + 0.974 V) outscores arriving (1 - alpha t / t_lim) and the robot circles its goal."""
    cfg = EnvConfig(beep=True)
    robot = np.array([0.0, 0.0, 0.0, 0.0, 0.3, 0.0, 0.4, 1.0, 0.0, 1.0])
    humans = np.array([[5.0, 5.0, 0.0, 0.0, 0.3]])
    blind = Planner(ConstantValue(), cfg)
    bounded = Planner(ConstantValue(), cfg, value_bound=True)
    t = 15.0
    reach = lambda d: np.hypot(d.vx * cfg.time_step, d.vy * cfg.time_step - 0.4) < 0.3  # noqa: E731
    assert not reach(blind.decide(robot, humans, t))
    assert reach(bounded.decide(robot, humans, t))
    for late in (40.0, 100.0):  # a deployed robot past the time limit plans as at its last step
        assert reach(bounded.decide(robot, humans, late))


def test_value_bound_is_saved_with_the_model(tmp_path):
    import json

    from l2b_nav.learn.network import ValueNetwork
    from l2b_nav.learn.planner import load_planner

    p = Planner(ValueNetwork(), EnvConfig(beep=True), value_bound=True, meta={"policy": "l2b_sarl"})
    p.save(tmp_path / "m.pt")
    assert load_planner(None, None, tmp_path / "m.pt").value_bound is True
    # a model file from before the option loads as it was trained: without the bound
    blob = torch.load(tmp_path / "m.pt", weights_only=True)
    meta = json.loads(blob["meta_json"])
    del meta["value_bound"]
    torch.save({"state_dict": blob["state_dict"], "meta_json": json.dumps(meta)}, tmp_path / "old.pt")
    assert load_planner(None, None, tmp_path / "old.pt").value_bound is False


def test_value_bound_keeps_ranking_the_actions_it_clips():
    """Where V exceeds the bound for several actions, the clip does not tie them: V still ranks them."""
    from l2b_nav.learn.planner import bounded_value

    cfg = EnvConfig()
    robot_next = np.zeros((3, 10))
    robot_next[:, 6] = 5.0  # all three next states 5 m from the goal: one bound
    v = np.array([0.9, 0.95, 0.2])
    out = bounded_value(v, robot_next, np.full(3, 20.0), cfg, 0.974)
    assert out[1] > out[0] > out[2] and out[2] == 0.2
    assert out[1] - out[0] < 1e-6  # the clipped ones sit (just) at the bound
    late = bounded_value(v, robot_next, np.full(3, 1e4), cfg, 0.974)
    assert late[0] > 0.0 and np.allclose(late, bounded_value(v, robot_next, np.full(3, 25.0), cfg, 0.974))


def test_decide_without_observe_and_record_leaves_the_planner_as_it_was():
    """The policy node's prewarm calls decide(observe=False, record=False) and relies on this."""
    import copy

    p = Planner(Planner.untrained("l2b_sarl").net, EnvConfig(beep=True), response_tracking=True,
                response_pooling=0.1)
    robot = np.array([0.0, -4.0, 0.0, 0.0, 0.3, 0.0, 4.0, 1.0, 0.0, 1.0])
    humans = np.array([[0.0, -3.3, 0.0, 0.0, 0.3], [0.5, -3.0, 0.2, 0.0, 0.3], [3.0, 3.0, 0.0, 0.0, 0.3]])
    p.decide(robot, humans, 0.0, ids=[7, 8, 9])
    p.record(robot, humans, 0.0, 1.0, True, ids=[7, 8, 9])  # a beep reached the two in front: scored next
    moved = humans.copy()
    moved[:2, 1] -= 0.2
    state = lambda: copy.deepcopy(vars(p._tracker))  # noqa: E731
    before = state()
    assert before["_pending"]  # something for a careless decide to change
    p.decide(robot, moved, 0.25, ids=[7, 8, 9], observe=False, record=False)
    assert state() == before
    p.decide(robot, moved, 0.25, ids=[7, 8, 9])  # the same inputs, deciding for real
    assert state() != before  # observe consumed the pending beep (the snapshot can see a change)
