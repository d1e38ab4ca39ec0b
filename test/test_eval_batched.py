"""eval.batched: episodes decided together are the episodes run_case decides one at a time (as the node)."""
import copy
import dataclasses

import numpy as np
import pytest
import torch

from l2b_nav.eval.batched import batchable, run_batch
from l2b_nav.eval.runner import episode_env, run_case, run_cases
from l2b_nav.learn.orca_policy import OrcaPolicy
from l2b_nav.learn.planner import load_planner
from l2b_nav.sim.metrics import episode_dict


def _metrics(world) -> dict:
    m = dataclasses.asdict(world.metrics)
    m.pop("trajectory")
    return m


@pytest.mark.parametrize("policy,beta", [("l2b_sarl", 0.2), ("sarl", None)])
@pytest.mark.parametrize("n", [5, 20])
def test_batched_episodes_are_the_one_at_a_time_episodes(policy, beta, n):
    torch.set_num_threads(1)
    planner = load_planner(policy, beta, num_threads=1)  # the deployed robot: guard and goal tie-break on
    assert batchable(planner) and planner.stall_window > 0 and planner.goal_tiebreak > 0
    cfg = episode_env(planner, n)
    cases = [0, 1, 2, 3, 4, 5]
    batched = run_batch(planner, cfg, cases, "test", crowd_cost=True, size=4)  # finished worlds make room
    for k, world in zip(cases, batched):
        ref = run_case(planner, cfg, k, "test", crowd_cost=True)
        assert _metrics(world) == _metrics(ref), k  # outcome, steps, time, beeps, path, return, crowd delay ...
        assert np.array_equal(world.robot_pos, ref.robot_pos) and np.array_equal(world.human_pos, ref.human_pos)


def test_decide_all_gives_each_robot_its_decide():
    torch.set_num_threads(1)
    planner = load_planner("l2b_sarl", 0.2, num_threads=1)
    cfg = episode_env(planner, 10)
    solo = [load_planner("l2b_sarl", 0.2, num_threads=1) for _ in range(3)]
    worlds = [run_case(p, cfg, k) for p, k in zip(solo, (7, 8, 9))]  # a tracker and guard with a history
    robots = [(copy.deepcopy(p.tracker), copy.deepcopy(p.guard)) for p in solo]
    obs = [(w.robot_state(), w.human_states(), w.time + 0.25) for w in worlds]
    together = planner.decide_all(*map(list, zip(*obs)), robots)
    assert together == [p.decide(*o) for p, o in zip(solo, obs)]
    assert [r[0]._pending for r in robots] == [p.tracker._pending for p in solo]


def test_run_cases_of_orca_and_of_a_plain_planner_keep_their_records():
    assert not batchable(OrcaPolicy(load_planner("sarl", num_threads=1).env_cfg))
    eps = run_cases(load_planner, ("sarl", None, None, 1), [5], [0, 1], "test", workers=1)[5]
    planner = load_planner("sarl", None, num_threads=1)
    ref = [episode_dict(k, run_case(planner, episode_env(planner, 5), k, "test", crowd_cost=True).metrics)
           for k in (0, 1)]
    assert eps == ref
