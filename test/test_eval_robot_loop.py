"""``eval --loop robot`` (eval.robot_loop): the policy node's robot loop offline, no ROS."""
from __future__ import annotations

import json

import pytest

from l2b_nav.__main__ import main
from l2b_nav.eval.batched import run_batch
from l2b_nav.eval.cli import _load_trained
from l2b_nav.eval.robot_loop import check_latency, run_loop
from l2b_nav.eval.runner import episode_env, run_case

CASES = [0, 1, 2]


def _figures(world):
    m = world.metrics
    return m.outcome, m.steps, m.time, m.path_length, m.beeps, m.min_separation


@pytest.mark.parametrize("env_set", [{}, {"kinematics": "unicycle"}])
def test_latency_zero_and_one_substep_is_lockstep(env_set):
    """No latency, one world step per tick: the node's rate trigger decides on the exact state, i.e. lockstep."""
    planner = _load_trained("l2b_sarl", 0.2, None, env_set)
    cfg = episode_env(planner, 5)
    lockstep = run_batch(planner, cfg, CASES, "val")
    loop = run_loop(planner, cfg, CASES, 0.0, "val", substeps=1)
    assert [_figures(w) for w in loop] == [_figures(w) for w in lockstep]


def test_one_episode_decision_makers_take_the_same_path():
    """A decision maker that is no plain Planner (a holonomic model tracked on a differential drive) runs one
    episode at a time: at latency 0 with one substep, its episodes are those of the lockstep runner."""
    tracked = _load_trained("l2b_sarl", None, _bundled(), {"kinematics": "unicycle"})
    cfg = episode_env(tracked, 5)
    lockstep = [run_case(tracked, cfg, k, "val") for k in CASES[:2]]
    assert [_figures(w) for w in run_loop(tracked, cfg, CASES[:2], 0.0, "val", substeps=1)] == \
        [_figures(w) for w in lockstep]


def _bundled():
    from l2b_nav.learn.planner import bundled_model_path

    return bundled_model_path("l2b_sarl", 0.2)


@pytest.mark.parametrize("latency, first_tick", [(0.1, 0.1), (0.25, 0.25), (0.13, 0.15)])
def test_ticks_decide_on_the_reading_latency_old(latency, first_tick):
    """The first tick comes ``latency`` (rounded up to the 0.05 s substep) after the start, then one every 0.25 s;
    until it the robot stands, and later decisions differ from lockstep's."""
    planner = _load_trained("l2b_sarl", 0.2, None)
    cfg = episode_env(planner, 10)
    trace = {}
    worlds = run_loop(planner, cfg, CASES, latency, "val", trace=trace)
    for k, world in zip(CASES, worlds):
        ticks = [t * 1e-9 for t, _, _ in trace[k]]
        assert ticks[0] == pytest.approx(first_tick) and ticks[1] - ticks[0] == pytest.approx(0.25)
        assert len(ticks) == pytest.approx(world.metrics.time / 0.25 - first_tick / 0.25, abs=1.01)
        assert world.metrics.steps == round(world.metrics.time / 0.05)  # the world moves in 0.05 s substeps
    lockstep = run_batch(planner, cfg, CASES, "val")
    assert [_figures(w) for w in worlds] != [_figures(w) for w in lockstep]


@pytest.mark.parametrize("bad", [-0.1, 1.5, float("nan"), "x", None])
def test_bad_latency_is_one_line_naming_it(bad):
    with pytest.raises(ValueError, match=r"--latency .* is invalid: expected seconds in \[0, 1\]"):
        check_latency(bad)


def test_eval_cli_robot_loop_writes_its_settings(tmp_path, capsys):
    out = tmp_path / "loop.json"
    assert main(["eval", "--policy", "l2b_sarl", "--humans", "5", "--cases", "2", "--stream", "val", "--workers", "1",
                 "--loop", "robot", "--latency", "0.12", "--json", str(out)]) == 0
    res = json.loads(out.read_text())
    assert (res["loop"], res["latency"], res["latency_applied"], res["substeps"], res["control_rate"]) == \
        ("robot", 0.12, 0.15, 5, 4.0)
    assert res["5"]["cases"] == 2 and "observation 0.15 s old" in capsys.readouterr().out
    assert main(["eval", "--policy", "l2b_sarl", "--humans", "5", "--cases", "2", "--latency", "0.1"]) == 2
    assert "--latency 0.1 needs --loop robot" in capsys.readouterr().err
