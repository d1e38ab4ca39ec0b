"""Gymnasium environment l2b_nav/CrowdNav-v0: env checker, full episodes, action tables, raw commands."""
from __future__ import annotations

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import l2b_nav  # noqa: F401  (registers the env)
from l2b_nav.sim.actions import action_table, num_actions
from l2b_nav.sim.env import HUMAN_FIELDS, ROBOT_FIELDS, CrowdNavEnv

S2 = math.sqrt(0.5)


@pytest.mark.parametrize("n, kinematics", [(0, "holonomic"), (5, "holonomic"), (20, "holonomic"), (5, "unicycle")])
def test_env_checker_passes(n, kinematics):
    env = CrowdNavEnv(num_humans=n, kinematics=kinematics)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env, skip_render_check=True)
    assert not caught, [str(w.message) for w in caught]  # the checker warns instead of failing for many issues


def test_registered_and_configurable_by_keyword():
    env = gym.make("l2b_nav/CrowdNav-v0", num_humans=7, beep=False, beta=0.3, reaction="gaussian")
    obs, info = env.reset(seed=0)
    inner = env.unwrapped
    assert isinstance(inner, CrowdNavEnv)
    assert (inner.cfg.num_humans, inner.cfg.beep, inner.cfg.beta, inner.cfg.reaction) == (7, False, 0.3, "gaussian")
    assert env.action_space.n == 9 and obs["humans"].shape == (7, 5)
    env.close()


@pytest.mark.parametrize("reaction", ["gaussian", "evac"])
def test_twenty_human_episodes_run_to_the_end_without_nans(reaction):
    env = CrowdNavEnv(num_humans=20, reaction=reaction)
    rng = np.random.default_rng(5)
    outcomes = []
    for episode in range(3):
        obs, _ = env.reset(seed=100 + episode)
        for _ in range(101):
            # mostly head for the goal so some episodes meet the crowd; beep half the time
            a = int(rng.integers(17)) if rng.random() < 0.5 else (10 if rng.random() < 0.5 else 2)
            obs, r, terminated, truncated, info = env.step(a)
            for v in obs.values():
                assert np.isfinite(v).all()
            assert math.isfinite(r) and math.isfinite(info["r_e"]) and math.isfinite(info["r_s"])
            assert r == pytest.approx(info["r_e"] + info["r_s"])
            assert np.isfinite(env.world.human_pos).all() and np.isfinite(env.world.human_vel).all()
            if terminated or truncated:
                break
        assert terminated or truncated
        assert info["outcome"] in ("success", "collision", "timeout")
        assert truncated == (info["outcome"] == "timeout")
        m = info["episode_metrics"]
        assert m.outcome == info["outcome"] and m.steps >= 1 and math.isfinite(m.min_separation)
        outcomes.append(info["outcome"])
    assert len(outcomes) == 3


def test_observation_layout():
    env = CrowdNavEnv(num_humans=4)
    obs, _ = env.reset(seed=3)
    assert len(ROBOT_FIELDS) == 10 and len(HUMAN_FIELDS) == 5
    np.testing.assert_allclose(obs["robot"], [0, -4, 0, 0, 0.3, 0, 4, 1.0, 0, 1.0])
    assert obs["humans"].shape == (4, 5) and obs["humans"].dtype == np.float32
    np.testing.assert_allclose(obs["humans"][:, 4], 0.3)
    obs, *_ = env.step(2)  # +y
    np.testing.assert_allclose(obs["robot"][:4], [0, -3.75, 0, 1.0], atol=1e-6)
    surface = np.linalg.norm(obs["humans"][:, :2] - obs["robot"][:2], axis=1) - obs["humans"][:, 4]
    np.testing.assert_array_equal(obs["closest"], obs["humans"][int(np.argmin(surface))])
    np.testing.assert_allclose(obs["humans"][:, :2], env.world.human_pos, atol=1e-5)
    np.testing.assert_allclose(obs["humans"][:, 2:4], env.world.human_vel, atol=1e-5)


def test_no_humans_observation():
    env = CrowdNavEnv(num_humans=0)
    obs, _ = env.reset(seed=0)
    assert obs["humans"].shape == (0, 5) and obs["closest"].tolist() == [0.0] * 5
    obs, r, terminated, truncated, info = env.step(16)
    assert info["d_t"] == math.inf and r == 0.0


# -- action tables (design doc §3.3) --------------------------------------------------------
def test_nine_action_table():
    t = action_table(False, 1.0)
    assert t.shape == (9, 3) and num_actions(False) == 9
    expected = [(1, 0), (S2, S2), (0, 1), (-S2, S2), (-1, 0), (-S2, -S2), (0, -1), (S2, -S2), (0, 0)]
    np.testing.assert_allclose(t[:, :2], expected, atol=1e-12)
    assert not t[:, 2].any()


def test_seventeen_action_table():
    t = action_table(True, 1.0)
    assert t.shape == (17, 3) and num_actions(True) == 17
    for k in range(8):
        angle = k * math.pi / 4
        np.testing.assert_allclose(t[k], [math.cos(angle), math.sin(angle), 0.0], atol=1e-12)
        np.testing.assert_allclose(t[8 + k], [math.cos(angle), math.sin(angle), 1.0], atol=1e-12)
    np.testing.assert_array_equal(t[16], [0.0, 0.0, 0.0])  # stand still, no beep
    assert t[2, 0] == 0.0 and t[0, 1] == 0.0  # exact zeros on the axes


def test_action_table_scales_with_v_pref():
    t = action_table(True, 0.5)
    np.testing.assert_allclose(np.linalg.norm(t[:16, :2], axis=1), 0.5)


@pytest.mark.parametrize(("action", "vel", "beep"), [(0, (1, 0), False), (3, (-S2, S2), False), (10, (0, 1), True),
                                                     (15, (S2, -S2), True), (16, (0, 0), False)])
def test_env_step_applies_the_action(action, vel, beep):
    env = CrowdNavEnv(num_humans=3)
    env.reset(seed=11)
    obs, r, terminated, truncated, info = env.step(action)
    np.testing.assert_allclose(env.world.robot_vel, vel, atol=1e-12)
    np.testing.assert_allclose(obs["robot"][:2], np.array([0, -4]) + 0.25 * np.array(vel), atol=1e-6)
    assert info["beep"] is beep and env.world.metrics.beeps == int(beep)


def test_nine_action_env_never_beeps():
    env = CrowdNavEnv(num_humans=3, beep=False)
    env.reset(seed=0)
    assert env.action_space.n == 9
    for a in range(9):
        assert env.step(a)[4]["beep"] is False
    with pytest.raises(ValueError, match="action"):
        env.step(9)


@pytest.mark.parametrize("bad", [-1, 17, 2.5, "3", None])
def test_invalid_action_index(bad):
    env = CrowdNavEnv(num_humans=2)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step(bad)


def test_numpy_integer_action():
    env = CrowdNavEnv(num_humans=2)
    env.reset(seed=0)
    env.step(np.int64(2))
    np.testing.assert_allclose(env.world.robot_vel, [0, 1])


def test_step_before_reset():
    with pytest.raises(RuntimeError, match="reset"):
        CrowdNavEnv().step_command(0.0, 0.0)


# -- raw command path (ROS face) -----------------------------------------------------------
def test_step_command_matches_the_discrete_action():
    a, b = CrowdNavEnv(num_humans=10), CrowdNavEnv(num_humans=10)
    a.reset(seed=9)
    b.reset(seed=9)
    for k in range(12):
        action = (2, 10, 1, 9, 16, 11)[k % 6]
        vx, vy, beep = action_table(True)[action]
        oa, ra, ta, tra, ia = a.step(action)
        ob, rb, tb, trb, ib = b.step_command(float(vx), float(vy), bool(beep))
        for key in oa:
            np.testing.assert_array_equal(oa[key], ob[key])
        assert (ra, ta, tra, ia["beep"], ia["reacted"]) == (rb, tb, trb, ib["beep"], ib["reacted"])
        if ta or tra:
            break


def test_step_command_clips_and_beeps():
    env = CrowdNavEnv(num_humans=0)
    env.reset(seed=0)
    obs, r, terminated, truncated, info = env.step_command(0.0, 5.0, True)
    np.testing.assert_allclose(obs["robot"][:4], [0, -3.75, 0, 1.0])
    assert info["beep"] is True and info["time"] == 0.25 and info["outcome"] is None
    assert set(info) >= {"r_e", "r_s", "d_t", "beep", "reacted", "human_overlaps", "outcome", "time"}


@pytest.mark.parametrize(("vx", "vy"), [(math.nan, 0.0), (0.0, math.inf), (-math.inf, math.nan)])
def test_step_command_rejects_non_finite_and_leaves_the_crowd(vx, vy):
    env = CrowdNavEnv(num_humans=5)
    env.reset(seed=4)
    env.step(2)
    pos, vel, t = env.world.human_pos.copy(), env.world.human_vel.copy(), env.world.time
    robot = env.world.robot_pos.copy()
    with pytest.raises(ValueError, match="finite"):
        env.step_command(vx, vy, True)
    np.testing.assert_array_equal(env.world.human_pos, pos)
    np.testing.assert_array_equal(env.world.human_vel, vel)
    np.testing.assert_array_equal(env.world.robot_pos, robot)
    assert env.world.time == t
    obs, *_ = env.step(2)
    assert all(np.isfinite(v).all() for v in obs.values())


def test_timeout_through_the_env_is_truncation():
    env = CrowdNavEnv(num_humans=0)
    env.reset(seed=0)
    for _ in range(99):
        obs, r, terminated, truncated, info = env.step(16)
        assert not (terminated or truncated)
    obs, r, terminated, truncated, info = env.step(16)
    assert truncated and not terminated and info["outcome"] == "timeout" and info["time"] == 25.0
    assert info["episode_metrics"].outcome == "timeout"


def test_success_through_the_env_is_termination():
    env = CrowdNavEnv(num_humans=0)
    env.reset(seed=0)
    for _ in range(31):
        obs, r, terminated, truncated, info = env.step(2)
    assert terminated and not truncated and info["outcome"] == "success"
    assert r == pytest.approx(1.0 - 0.1 * 7.75 / 25.0)


def test_rgb_render():
    env = CrowdNavEnv(num_humans=3, render_mode="rgb_array")
    env.reset(seed=0)
    env.step(10)
    img = env.render()
    assert img.ndim == 3 and img.shape[2] == 3 and img.dtype == np.uint8 and img.std() > 0
    with pytest.raises(ValueError, match="render_mode"):
        CrowdNavEnv(render_mode="human")


def test_unicycle_env_turns_and_reports_its_heading():
    env = CrowdNavEnv(num_humans=3, kinematics="unicycle", beep=True)
    assert env.action_space.n == 25
    obs, _ = env.reset(options={"case": 2})
    theta0 = float(obs["robot"][8])
    obs, *_ = env.step(11)  # turn in place at +omega_max
    assert float(obs["robot"][8]) == pytest.approx(theta0 + 0.5, abs=1e-6)
    obs2, *_ = env.step_command(1.0, 0.0, False)
    assert float(obs2["robot"][2]) == pytest.approx(math.cos(theta0 + 0.5), abs=1e-6)
