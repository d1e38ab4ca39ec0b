"""EnvConfig validation: bad values raise ValueError naming the parameter; config/env.yaml matches the code."""
from __future__ import annotations

import math
from dataclasses import fields
from pathlib import Path

import pytest

from l2b_nav.sim.config import EnvConfig
from l2b_nav.sim.env import CrowdNavEnv

ENV_YAML = Path(__file__).resolve().parents[1] / "config" / "env.yaml"

BAD = [
    ("num_humans", -1), ("num_humans", 51), ("num_humans", 2.5), ("num_humans", "5"), ("num_humans", True),
    ("num_humans", None),
    ("human_radius", 0.0), ("human_radius", -0.3), ("robot_radius", 0.0), ("robot_radius", -1),
    ("reaction", "panic"), ("reaction", ""), ("reaction", None), ("beep_zone", "back"),
    ("time_step", 0.0), ("time_step", -0.25), ("time_step", math.nan), ("time_step", math.inf),
    ("time_limit", math.nan), ("time_limit", 0), ("beta", math.nan), ("beta", -0.1), ("beta", "0.2"),
    ("eta", math.inf), ("alpha", -1.0), ("beep_range", 0.0), ("discomfort_dist", -0.2),
    ("v_pref", 0.0), ("human_v_pref", math.nan), ("collision_penalty", 0.5), ("success_reward", 0.0),
    ("circle_radius", -4.0), ("max_neighbors", 0), ("max_neighbors", 1.5),
    ("robot_visible", "yes"), ("robot_visible", 1), ("robot_visible", None), ("beep", 0),
]


@pytest.mark.parametrize(("name", "value"), BAD, ids=[f"{n}={v!r}" for n, v in BAD])
def test_bad_value_raises_value_error_naming_parameter(name, value):
    with pytest.raises(ValueError, match=rf"\b{name}\b"):
        EnvConfig(**{name: value})


@pytest.mark.parametrize(("name", "value"), [("num_humans", 51), ("reaction", "panic"), ("time_step", 0.0)])
def test_bad_value_through_env_keywords_and_replace(name, value):
    with pytest.raises(ValueError, match=name):
        CrowdNavEnv(**{name: value})
    with pytest.raises(ValueError, match=name):
        EnvConfig().replace(**{name: value})


def test_messages_state_the_allowed_range():
    with pytest.raises(ValueError, match=r"\[0, 50\]"):
        EnvConfig(num_humans=51)
    with pytest.raises(ValueError, match="gaussian"):
        EnvConfig(reaction="panic")
    with pytest.raises(ValueError, match="> 0"):
        EnvConfig(time_step=-1.0)


def test_time_step_longer_than_time_limit_is_rejected():
    with pytest.raises(ValueError, match="time_step"):
        EnvConfig(time_step=30.0, time_limit=25.0)


def test_limits_are_inclusive_and_ints_become_floats():
    assert EnvConfig(num_humans=0).num_humans == 0
    assert EnvConfig(num_humans=50).num_humans == 50
    cfg = EnvConfig(time_step=1, beta=0)
    assert isinstance(cfg.time_step, float) and cfg.time_step == 1.0
    assert isinstance(cfg.beta, float) and cfg.beta == 0.0


def test_unknown_parameter_is_rejected():
    with pytest.raises(ValueError, match="num_human"):
        EnvConfig.from_dict({"num_human": 5})


def test_env_yaml_lists_every_parameter_with_the_code_defaults():
    from_file = EnvConfig.from_yaml(ENV_YAML)
    assert from_file == EnvConfig()
    text = ENV_YAML.read_text()
    for f in fields(EnvConfig):
        line = next((ln for ln in text.splitlines() if ln.startswith(f.name + ":")), None)
        assert line is not None, f"{f.name} missing from config/env.yaml"
        assert "#" in line, f"{f.name} has no source comment in config/env.yaml"


def test_from_yaml_overrides_are_validated(tmp_path):
    p = tmp_path / "env.yaml"
    p.write_text("num_humans: 10\nbeta: 0.3\n")
    cfg = EnvConfig.from_yaml(p, beta=0.4)
    assert (cfg.num_humans, cfg.beta) == (10, 0.4)
    with pytest.raises(ValueError, match="num_humans"):
        EnvConfig.from_yaml(p, num_humans=-3)


def test_every_env_key_is_documented_in_the_training_page():
    """docs/training.md's table of environment keys names every EnvConfig field (a key nobody can find is a bug)."""
    from dataclasses import fields
    from pathlib import Path

    page = (Path(__file__).resolve().parents[1] / "docs" / "training.md").read_text()
    table = page[page.index("## Environment keys"):]
    missing = [f.name for f in fields(EnvConfig) if f"`{f.name}`" not in table]
    assert not missing, missing
