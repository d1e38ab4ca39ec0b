"""eval on a differential drive: a unicycle model in its world, and the holonomic-policy baseline (learn.tracker)."""
from __future__ import annotations

import numpy as np
import pytest

from l2b_nav.eval.cli import _load_trained
from l2b_nav.eval.runner import episode_env, run_case
from l2b_nav.learn.planner import Planner, bundled_model_path, load_planner
from l2b_nav.learn.tracker import TrackedPlanner
from l2b_nav.sim.config import EnvConfig


def test_holonomic_model_in_a_unicycle_world_is_tracked():
    holonomic = bundled_model_path("l2b_sarl", 0.2)  # explicit: the bundled default follows the world
    planner = _load_trained("l2b_sarl", 0.2, holonomic, {"kinematics": "unicycle"}, 2.0, 0.01)
    assert isinstance(planner, TrackedPlanner) and not planner.planner.env_cfg.unicycle
    cfg = episode_env(planner, 5)
    assert cfg.unicycle and cfg.omega_max == 2.0
    world = run_case(planner, cfg, 0)
    assert world.done and world.robot_theta != 0.0
    assert planner.meta["tracker"].startswith("learn.tracker")


def test_unicycle_model_file_loads_and_runs_in_its_world(tmp_path):
    cfg = EnvConfig(kinematics="unicycle", accel_max=2.0)
    path = Planner.untrained("sarl", cfg, seed=3).save(tmp_path / "model.pt")
    planner = load_planner("sarl", None, path)
    assert planner.env_cfg.unicycle and planner.heading_feature and len(planner.actions) == 13
    world = run_case(planner, planner.env_cfg.replace(num_humans=5), 1)
    assert world.done
    with pytest.raises(ValueError, match="kinematics=holonomic is invalid for a unicycle model"):
        _load_trained("sarl", None, path, {"kinematics": "holonomic"})


def test_batched_unicycle_eval_equals_one_episode_at_a_time(tmp_path):
    from l2b_nav.eval.batched import run_batch

    cfg = EnvConfig(kinematics="unicycle", accel_max=2.0, num_humans=5)
    path = Planner.untrained("l2b_sarl", cfg, seed=4).save(tmp_path / "model.pt")
    planner = load_planner("l2b_sarl", 0.2, path)
    cases = [0, 1, 2]
    batch = run_batch(planner, cfg, cases, "test")
    for k, w in zip(cases, batch):
        one = run_case(planner, cfg, k, "test")
        assert (one.metrics.outcome, one.metrics.steps) == (w.metrics.outcome, w.metrics.steps)
        np.testing.assert_array_equal(one.robot_pos, w.robot_pos)
