"""Circle-crossing scenarios: determinism per seed, disjoint seed streams, CrowdNav's placement rules."""
from __future__ import annotations

import numpy as np
import pytest

from l2b_nav.sim.config import EnvConfig
from l2b_nav.sim.env import CrowdNavEnv
from l2b_nav.sim.scenario import STREAMS, case_rng, circle_crossing


def _key(s) -> bytes:
    return np.concatenate([s.human_starts.ravel(), s.human_goals.ravel()]).tobytes()


@pytest.mark.parametrize("n", [0, 1, 5, 20])
def test_same_case_gives_the_same_scenario(n):
    cfg = EnvConfig(num_humans=n)
    for stream in STREAMS:
        for k in (0, 7, 499):
            a = circle_crossing(cfg, case_rng(stream, k))
            b = circle_crossing(cfg, case_rng(stream, k))
            for field in ("robot_start", "robot_goal", "human_starts", "human_goals", "human_radii"):
                assert np.array_equal(getattr(a, field), getattr(b, field))
            assert a.human_starts.shape == (n, 2)


def test_different_cases_differ():
    cfg = EnvConfig(num_humans=5)
    keys = {_key(circle_crossing(cfg, case_rng("test", k))) for k in range(100)}
    assert len(keys) == 100


def test_seed_streams_are_disjoint():
    """No case of one stream repeats a case of another (same index or any other index)."""
    cfg = EnvConfig(num_humans=5)
    seen: dict[bytes, tuple[str, int]] = {}
    for stream in ("test", "val", "train"):
        for k in range(150):
            key = _key(circle_crossing(cfg, case_rng(stream, k)))
            assert key not in seen, f"{stream} case {k} equals {seen[key]}"
            seen[key] = (stream, k)
    # the raw generators differ too, not just the placed humans
    draws = {s: case_rng(s, 3).random(4).tobytes() for s in STREAMS}
    assert len(set(draws.values())) == len(STREAMS)


#: test case 0 at N=5, human 0's start, as generated when the test stream was fixed
PINNED_TEST_0_HUMAN_0 = [-2.5690336124453186, 2.631475178504232]


def test_test_case_is_pinned():
    """Test case k must be reproducible forever: a change of the generator shows up here."""
    first = circle_crossing(EnvConfig(num_humans=5), case_rng("test", 0)).human_starts
    again = circle_crossing(EnvConfig(num_humans=5), np.random.default_rng([0x12B, 0, 0])).human_starts
    assert np.array_equal(first, again)
    np.testing.assert_allclose(first[0], PINNED_TEST_0_HUMAN_0, atol=1e-12)


def test_bad_stream_or_index():
    with pytest.raises(ValueError, match="stream"):
        case_rng("training", 0)
    with pytest.raises(ValueError, match="index"):
        case_rng("test", -1)


@pytest.mark.parametrize("n", [5, 20])
def test_layout_follows_crowdnav_circle_crossing(n):
    cfg = EnvConfig(num_humans=n)
    for k in range(20):
        s = circle_crossing(cfg, case_rng("train", k))
        np.testing.assert_array_equal(s.robot_start, [0.0, -4.0])
        np.testing.assert_array_equal(s.robot_goal, [0.0, 4.0])
        np.testing.assert_array_equal(s.human_goals, -s.human_starts)
        np.testing.assert_array_equal(s.human_radii, np.full(n, 0.3))
        r = np.linalg.norm(s.human_starts, axis=1)
        # 4 m circle plus uniform noise of +-0.5 m per axis
        assert np.all(r > 4.0 - 0.5 * np.sqrt(2) - 1e-9) and np.all(r < 4.0 + 0.5 * np.sqrt(2) + 1e-9)
        # every start/goal is at least r_i + r_j + d_disc from every other start/goal (and the robot's)
        pts = np.concatenate([[s.robot_start, s.robot_goal], s.human_starts, s.human_goals])
        d = np.linalg.norm(pts[:, None] - pts[None], axis=-1)
        i, j = np.triu_indices(len(pts), 1)
        human_i_and_goal = (i >= 2) & (j == i + n)  # a human's own start and goal are 8 m apart anyway
        assert np.all(d[i, j][~human_i_and_goal] >= 0.3 + 0.3 + 0.2 - 1e-9)


def test_env_reset_seed_and_case_options_are_deterministic():
    env = CrowdNavEnv(num_humans=5)
    a, _ = env.reset(seed=42)
    a2, _ = env.reset()  # the next episode of seed 42
    b, _ = env.reset(seed=42)
    b2, _ = env.reset()
    np.testing.assert_array_equal(a["humans"], b["humans"])
    np.testing.assert_array_equal(a2["humans"], b2["humans"])
    assert not np.array_equal(a["humans"], a2["humans"])
    c, _ = env.reset(seed=43)
    assert not np.array_equal(a["humans"], c["humans"])
    case, _ = env.reset(options={"stream": "test", "case": 3})
    ref = circle_crossing(env.cfg, case_rng("test", 3))
    np.testing.assert_allclose(case["humans"][:, :2], ref.human_starts.astype(np.float32))
    # the case does not depend on the env's own seed
    env.reset(seed=1)
    case2, _ = env.reset(options={"stream": "test", "case": 3})
    np.testing.assert_array_equal(case["humans"], case2["humans"])


def test_too_many_humans_for_the_circle_is_a_clear_error():
    with pytest.raises(RuntimeError, match="num_humans"):
        circle_crossing(EnvConfig(num_humans=50), case_rng("test", 0), max_restarts=2)
