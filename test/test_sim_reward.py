"""Reward of paper Eq. (5)-(7): every branch of R_e and R_s (R_s times the time step, its beep term on the
centre distance)."""
from __future__ import annotations

import numpy as np
import pytest

from l2b_nav.sim.config import EnvConfig
from l2b_nav.sim.reward import reward, reward_env, reward_social

# beta 0.2, eta 0.5, r_b 1.0, d_disc 0.2, alpha 0.1, t_lim 25, time step 0.25; both radii 0.3 m, so the beep
# term's centre distance is the surface distance d_t + 0.6
RAW = EnvConfig()
DT = 0.25


# -- R_e (Eq. 6) ---------------------------------------------------------------------------
@pytest.mark.parametrize("t", [0.25, 10.0, 25.0])
def test_re_goal_decays_with_time(t):
    assert reward_env(1.0, True, t, RAW) == pytest.approx(1.0 - 0.1 * t / 25.0)


def test_re_goal_values():
    assert reward_env(0.5, True, 12.5, RAW) == pytest.approx(0.95)
    cfg = EnvConfig(alpha=0.5, time_limit=10.0, time_step=0.25)
    assert reward_env(0.5, True, 5.0, cfg) == pytest.approx(0.75)


@pytest.mark.parametrize("d_t", [-0.6, -0.01, -1e-9])
def test_re_collision(d_t):
    assert reward_env(d_t, False, 3.0, RAW) == pytest.approx(-0.25)


def test_re_collision_takes_precedence_over_the_goal():
    # The code checks collision first (CrowdNav's order; the paper lists the goal case first,
    # but the episode ends as a collision, so the collision reward is paid).
    assert reward_env(-0.1, True, 3.0, RAW) == pytest.approx(-0.25)


@pytest.mark.parametrize("d_t", [0.0, 0.1, 5.0, np.inf])
def test_re_otherwise_zero(d_t):
    assert reward_env(d_t, False, 3.0, RAW) == 0.0


def test_re_collision_penalty_is_configurable():
    assert reward_env(-0.1, False, 1.0, EnvConfig(collision_penalty=-1.0)) == -1.0


# -- R_s (Eq. 7) ---------------------------------------------------------------------------
@pytest.mark.parametrize("d_t", [0.0, 0.1, 0.3, 0.39])
def test_rs_beep_within_range(d_t):
    """Centre distance d_t + 0.6 below r_b = 1 m: beta (d - r_b), times the time step."""
    assert reward_social(d_t, True, RAW) == pytest.approx(DT * 0.2 * (d_t + 0.6 - 1.0))


def test_rs_beep_branch_comes_before_discomfort():
    # d_t = 0.1 < d_disc and beeping: beta branch (Eq. 7 "if ... else if"), not eta
    assert reward_social(0.1, True, RAW) == pytest.approx(DT * 0.2 * (0.7 - 1.0))
    assert reward_social(0.1, True, RAW) != pytest.approx(DT * 0.5 * (0.1 - 0.2))


@pytest.mark.parametrize("d_t", [0.0, 0.05, 0.19])
def test_rs_discomfort_without_beep(d_t):
    assert reward_social(d_t, False, RAW) == pytest.approx(DT * 0.5 * (d_t - 0.2))


@pytest.mark.parametrize(("d_t", "beep"), [(0.2, False), (0.5, False), (0.4, True), (0.6, True), (1.5, True),
                                          (np.inf, True), (np.inf, False)])
def test_rs_otherwise_zero(d_t, beep):
    """A beep whose centre distance is r_b or more costs nothing (surface 0.6 m = centre 1.2 m: out of reach)."""
    assert reward_social(d_t, beep, RAW) == 0.0


def test_rs_beta_and_eta_are_the_factors():
    cfg = EnvConfig(beta=0.4, eta=0.9)
    assert reward_social(0.2, True, cfg) == pytest.approx(DT * 0.4 * (0.8 - 1.0))
    assert reward_social(0.1, False, cfg) == pytest.approx(DT * 0.9 * -0.1)


def test_rs_is_scaled_by_the_time_step_and_the_radii_set_the_beep_distance():
    assert reward_social(0.2, True, EnvConfig(time_step=0.1)) == pytest.approx(0.1 * 0.2 * (0.8 - 1.0))
    small = EnvConfig(robot_radius=0.2, human_radius=0.2)  # centre distance d_t + 0.4
    assert reward_social(0.5, True, small) == pytest.approx(DT * 0.2 * (0.9 - 1.0))


@pytest.mark.parametrize(("name", "value"), [("rs_time_scaling", False), ("beep_distance", "surface")])
def test_a_retired_reward_variant_is_refused_and_its_only_value_accepted(name, value):
    """A model's recorded env may still name the retired keys at their only value; any other value is an error."""
    from l2b_nav.sim.config import RETIRED

    assert EnvConfig.from_dict({name: RETIRED[name], "beta": 0.3}) == EnvConfig(beta=0.3)
    with pytest.raises(ValueError, match=rf"{name}={value!r} is invalid: .*removed"):
        EnvConfig.from_dict({name: value})


def test_reward_is_vectorised_and_returns_both_terms():
    d = np.array([-0.1, 0.1, 0.1, 0.5, 2.0])
    reached = np.array([False, False, True, False, True])
    beep = np.array([False, False, True, True, False])
    r_e, r_s = reward(d, reached, beep, 5.0, RAW)
    np.testing.assert_allclose(r_e, [-0.25, 0.0, 1 - 0.1 * 5 / 25, 0.0, 1 - 0.1 * 5 / 25])
    np.testing.assert_allclose(r_s, [DT * 0.5 * -0.3, DT * 0.5 * -0.1, DT * 0.2 * -0.3, 0.0, 0.0])


@pytest.mark.parametrize("cfg", [RAW, EnvConfig(time_step=0.1), EnvConfig(beta=0.4, eta=0.9, alpha=0.3,
                                                                           collision_penalty=-1.0),
                                 EnvConfig(beta=0.3)])
def test_scalar_reward_equals_the_vectorised_one(cfg):
    """The simulator's scalar hot path (reward_scalar) gives bit-identical values to reward()."""
    from l2b_nav.sim.reward import reward_scalar

    for d_t in (-0.7, -1e-12, 0.0, 0.05, 0.1999, 0.2, 0.5, 0.9999, 1.0, 1.7, np.inf):
        for reached in (False, True):
            for beep in (False, True):
                for t in (0.25, 7.75, 25.0):
                    r_e, r_s = reward(d_t, reached, beep, t, cfg)
                    assert reward_scalar(d_t, reached, beep, t, cfg) == (float(r_e), float(r_s))


def _discounted_returns(rewards, discount):
    out, g = [], 0.0
    for r in reversed(rewards):
        g = r + discount * g
        out.append(g)
    return out[::-1]


@pytest.mark.parametrize("n", [5, 10])
def test_return_bound_is_never_below_a_real_return(n):
    """Every state of real episodes (ORCA robot, beeping now and then) returns at most the bound."""
    from l2b_nav.learn.orca_policy import OrcaPolicy
    from l2b_nav.sim.reward import return_bound
    from l2b_nav.sim.scenario import case_rng
    from l2b_nav.sim.world import World

    cfg = EnvConfig(num_humans=n, beep=True, beta=0.2)
    discount = 0.9 ** (cfg.time_step * cfg.v_pref)
    orca, checked, tight = OrcaPolicy(cfg, safety_space=0.0), 0, 0
    for case in range(6):
        world = World(cfg, rng=case_rng("val", case))
        d_goal, times, rewards = [], [], []
        while not world.done:
            d_goal.append(float(np.hypot(*(world.robot_goal - world.robot_pos))))
            times.append(world.time)
            d = orca.decide(world.robot_state(), world.human_states(), world.time)
            rewards.append(world.step(d.vx, d.vy, beep=world.time % 2.0 < 0.25).reward)
        bound = return_bound(np.array(d_goal), np.array(times), cfg, discount)
        returns = np.array(_discounted_returns(rewards, discount))
        assert (returns <= bound + 1e-9).all()
        checked += len(returns)
        tight += int((bound - returns < 0.05).sum())
    assert checked > 100 and tight > 10  # a bound that is not far above what real episodes get


def test_return_bound_next_to_the_goal_is_the_goal_reward():
    from l2b_nav.sim.reward import return_bound

    cfg = EnvConfig()
    assert return_bound(0.2, 15.0, cfg, 0.97) == pytest.approx(1.0 - cfg.alpha * 15.25 / cfg.time_limit)
    far = return_bound(np.array([1.0, 5.0, 9.0]), 0.0, cfg, 0.97)
    assert far[0] > far[1] > far[2] > 0.0
    assert return_bound(1.0, 1e6, cfg, 0.97) == 0.0  # the goal reward is gone: nothing positive is left
