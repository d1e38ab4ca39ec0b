"""l2b_nav.ros.model_switch: loading the policy node's planner and switching it live, without ROS."""
from __future__ import annotations

import subprocess
import sys
from types import SimpleNamespace

import numpy as np
import pytest

from l2b_nav.ros.model_switch import ModelSwitch, apply_guards, describe, model_key, one_line, warm_up
from l2b_nav.sim.config import EnvConfig

P = {"policy": "l2b_sarl", "beta": 0.2, "model_path": "", "num_threads": 1, "stall_window": 2.0,
     "goal_tiebreak": 0.01}


class FakePlanner:
    def __init__(self, p, fail=False):
        self.key, self.env_cfg, self.fail = model_key(p), EnvConfig(), fail
        self.meta, self.actions = {"policy": p["policy"], "beta": p["beta"]}, list(range(17))
        self.calls, self.discarded = [], 0

    def decide(self, robot_state, humans, t, ids=None, observe=True, record=True):
        self.calls.append((np.array(robot_state), np.array(humans), t))
        if self.fail:
            raise RuntimeError("no numbers today")
        return SimpleNamespace(vx=0.0, vy=1.0, beep=False)

    def discard_episode(self):
        self.discarded += 1


class Loader:
    """A fake load_planner: a model per (policy, beta, model_path); 'missing.pt' cannot be loaded."""

    def __init__(self):
        self.loaded = []

    def __call__(self, p):
        if p["model_path"] == "missing.pt":
            raise FileNotFoundError("model file missing.pt not found\n(train one with python -m l2b_nav train)")
        self.loaded.append(model_key(p))
        return FakePlanner(p)


def test_no_model_change_loads_nothing():
    loader = Loader()
    sw = ModelSwitch(loader=loader)
    assert sw.validate(P, {}) is None and sw.validate(P, {"stall_window": 0.0}) is None
    assert sw.validate(P, {"beta": 0.2}) is None  # the same model again
    assert loader.loaded == [] and sw.take(P) is None


def test_a_model_change_loads_at_validation_and_is_handed_over_once_applied():
    loader = Loader()
    sw = ModelSwitch(loader=loader)
    assert sw.validate(P, {"beta": 0.4}) is None
    assert loader.loaded == [("l2b_sarl", 0.4, "")]  # loaded before the change is accepted
    assert sw.take(P) is None  # the change did not apply (another callback refused it): nothing to install
    assert sw.validate(P, {"beta": 0.4}) is None
    planner = sw.take({**P, "beta": 0.4})
    assert planner.key == ("l2b_sarl", 0.4, "") and sw.take({**P, "beta": 0.4}) is None  # handed over once
    sw.validate(P, {"policy": "sarl", "beta": 0.1})  # several at once (set_parameters_atomically)
    assert sw.take({**P, "policy": "sarl", "beta": 0.1}).key == ("sarl", 0.1, "")


def test_a_failed_load_refuses_the_change_with_one_line():
    sw = ModelSwitch(loader=Loader())
    why = sw.validate(P, {"model_path": "missing.pt"})
    assert why == "model not switched: model file missing.pt not found"
    assert sw.take({**P, "model_path": "missing.pt"}) is None


def test_beta_alone_cannot_pick_a_bundled_model_while_model_path_is_set():
    loader = Loader()
    sw = ModelSwitch(loader=loader)
    current = {**P, "model_path": "mine.pt"}
    why = sw.validate(current, {"beta": 0.1})
    assert why == "beta=0.1 picks a bundled model, but model_path='mine.pt' is set: set model_path to '' as well"
    assert loader.loaded == []
    assert sw.validate(current, {"beta": 0.1, "model_path": ""}) is None  # both: the bundled model
    assert sw.validate(current, {"model_path": "other.pt"}) is None


def test_a_site_keeper_wraps_every_planner():
    seen = []

    class Site:
        def robot(self, robust, what):
            seen.append(what)
            return SimpleNamespace(robust=robust)

    sw = ModelSwitch(site=Site(), loader=Loader())
    assert sw.load(P).robust.key == ("l2b_sarl", 0.2, "")
    sw.validate(P, {"policy": "sarl"})
    assert sw.take({**P, "policy": "sarl"}).robust.key[0] == "sarl"
    assert seen == ["policy='l2b_sarl' model_path=''", "policy='sarl' model_path=''"]


def test_guards_warm_up_and_description():
    planner = FakePlanner(P)
    planner.stall_window = planner.goal_tiebreak = 5.0
    apply_guards(planner, P)
    assert (planner.stall_window, planner.goal_tiebreak) == (2.0, 0.01)
    stub = SimpleNamespace()
    apply_guards(stub, P)  # a planner without them is left as it is
    assert not hasattr(stub, "stall_window")
    assert warm_up(planner) is None and len(planner.calls) == 3 and planner.discarded == 1
    robot, humans, t = planner.calls[0]
    assert robot.shape == (10,) and humans.shape == (5, 5) and t == 0.0
    failing = FakePlanner(P, fail=True)
    assert warm_up(failing) == "planner warm-up failed: no numbers today" and failing.discarded == 1
    assert describe(planner, P) == "policy=l2b_sarl beta=0.2 v_pref=1.0 r_b=1.0 actions=17 model=bundled"
    assert describe(planner, {**P, "model_path": "m.pt"}).endswith("model=m.pt")


def test_one_line():
    assert one_line(ValueError("first\nsecond")) == "first" and one_line(ValueError("")) == "ValueError"


def test_the_real_planners_share_one_decide_signature():
    """The node calls decide(robot_state, humans, t, ids=..., observe=..., record=...) on a planner and on a site's
    handover alike; omega= (a unicycle's turn rate) on a planner only (site_memory is refused with unicycle)."""
    import inspect

    from l2b_nav.learn.handover import Handover
    from l2b_nav.learn.planner import Planner

    names = ["self", "robot_state", "humans", "t", "ids", "observe", "record"]
    assert list(inspect.signature(Handover.decide).parameters) == names
    assert list(inspect.signature(Planner.decide).parameters) == names + ["omega"]


def test_concern_modules_import_without_ros():
    """The policy node's concerns run without ROS: importing them with rclpy, rcl_interfaces and the message
    packages unavailable works."""
    code = ("import sys\n"
            "for m in ('rclpy', 'rcl_interfaces', 'geometry_msgs', 'sensor_msgs', 'std_msgs', 'nav_msgs', "
            "'rosgraph_msgs'):\n"
            "    sys.modules[m] = None\n"
            "import l2b_nav.ros.clock_follow, l2b_nav.ros.latency, l2b_nav.ros.model_switch, "
            "l2b_nav.ros.observations, l2b_nav.ros.site_keeper, l2b_nav.sense.tracking, l2b_nav.ros.params, "
            "l2b_nav.ros.motion\n"
            "print('ok')\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0 and proc.stdout.strip() == "ok", proc.stderr


@pytest.mark.parametrize("p", [P, {**P, "policy": "sarl"}])
def test_loader_default_loads_the_bundled_model(p):
    planner = ModelSwitch().load(p)
    assert planner.meta["policy"] == p["policy"] and planner.meta["beta"] == 0.2
