"""The committed list of removed knobs (docs/removed_knobs.json) against what a user can set today."""
import json

from l2b_nav.knobs import REMOVED, knobs, still_present


def test_no_removed_knob_is_back():
    present = knobs()
    removed = json.loads(REMOVED.read_text())["removed"]
    assert set(removed) <= set(present) | {"verb:*"}, "the removed list names a place the counter does not know"
    assert still_present(removed, present) == []


def test_the_check_finds_a_knob_that_is_back():
    present = {"verb:eval": ["--humans", "--query-env"], "train_keys": ["seed"]}
    removed = {"verb:eval": ["--query-env"], "train_keys": ["ema_decay"]}
    assert still_present(removed, present) == ["verb:eval --query-env"]


def test_every_verb_has_options():
    present = knobs()
    assert "--humans" in present["verb:eval"] and "--stall-window" in present["verb:eval"]
    assert "closest_only" in present["train_keys"] and "compliance" in present["env_keys"]
