"""The metric code every table goes through: summarize, wilson, selection_score, crowd cost."""
from __future__ import annotations

import math

import pytest

from l2b_nav.sim.metrics import crowd_cost, mean_ci, selection_score, summarize, wilson


def ep(outcome, time, steps, beeps=0, disc=0, sep=0.5, path=8.0, **extra):
    return {"case": 0, "outcome": outcome, "time": time, "steps": steps, "beeps": beeps, "discomfort_steps": disc,
            "min_separation": sep, "path_length": path, **extra}


def test_summarize_hand_made_episodes():
    eps = [ep("success", 10.0, 40, beeps=4, disc=2, sep=0.4, path=9.0),
           ep("success", 12.0, 48, beeps=0, disc=0, sep=0.2, path=11.0),
           ep("collision", 3.0, 12, beeps=6, disc=1, sep=-0.1),
           ep("timeout", 25.0, 100, sep=math.inf)]
    s = summarize(eps)
    assert (s["success"], s["collision"], s["timeout"]) == (0.5, 0.25, 0.25)
    assert s["time"] == 11.0  # successful episodes only
    assert s["path_length"] == 10.0
    assert s["beep_frequency"] == pytest.approx(10 / 200)  # per step, over all episodes
    assert s["discomfort_frequency"] == pytest.approx(3 / 200)
    assert s["min_separation"] == pytest.approx((0.4 + 0.2 - 0.1) / 3)  # infinite separations left out
    assert s["cases"] == 4 and s["success_ci95"] == wilson(0.5, 4)
    assert "crowd_delay" not in s  # not measured in these episodes


def test_summarize_without_successes_and_empty():
    s = summarize([ep("collision", 2.0, 8), ep("timeout", 25.0, 100)])
    assert s["time"] is None and s["path_length"] is None and s["success"] == 0.0
    with pytest.raises(ValueError, match="no episodes"):
        summarize([])


def test_wilson_known_values():
    lo, hi = wilson(0.5, 100)
    assert lo == pytest.approx(0.4038, abs=1e-4) and hi == pytest.approx(0.5962, abs=1e-4)
    assert wilson(1.0, 500)[1] == 1.0 and wilson(1.0, 500)[0] == pytest.approx(0.9924, abs=1e-4)
    assert wilson(0.0, 10)[0] == 0.0 and 0.0 < wilson(0.0, 10)[1] < 0.35
    lo, hi = wilson(0.95, 500)
    assert lo < 0.95 < hi and hi - lo < 0.05


def test_selection_score():
    table = {"5": {"success": 1.0, "time": 10.0}, "20": {"success": 0.8, "time": 14.0}, "score": 123.0}
    assert selection_score(table) == pytest.approx(0.9 - 0.01 * 12.0)  # non-density keys ignored
    none = {"5": {"success": 0.0, "time": None}}
    assert selection_score(none) == pytest.approx(-0.25)  # 25 s when nobody arrived


def test_crowd_cost_means_and_interval():
    eps = [ep("success", 10, 40, human_overlaps=2, reactions=4, crowd_delay=0.5),
           ep("success", 10, 40, human_overlaps=0, reactions=0, crowd_delay=0.0),
           ep("collision", 3, 12, human_overlaps=4, reactions=2, crowd_delay=1.0)]
    c = crowd_cost(eps)
    assert c["human_overlaps"] == 2.0 and c["reactions"] == 2.0 and c["crowd_delay"] == 0.5
    lo, hi = c["crowd_delay_ci95"]
    assert lo < 0.5 < hi and hi - 0.5 == pytest.approx(0.5 - lo)
    assert summarize(eps)["crowd_delay"] == 0.5
    # a key missing in one episode is left out rather than averaged over the others
    assert "crowd_delay" not in crowd_cost(eps + [ep("success", 9, 36, human_overlaps=0, reactions=0)])
    assert mean_ci([1.0]) == [1.0, 1.0]


def test_eval_stored_writes_the_models_own_table_with_its_sha256(tmp_path, capsys):
    import json

    from l2b_nav.__main__ import main
    from l2b_nav.eval.cli import file_sha256
    from l2b_nav.learn.planner import bundled_model_path

    out = tmp_path / "sarl.json"
    raw = ["--stall-window", "0", "--goal-tiebreak", "0"]  # the stored table is of the learnt decision alone
    assert main(["eval", "--policy", "sarl", "--stored", *raw, "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    meta = json.loads(bundled_model_path("sarl").with_suffix(".json").read_text())
    assert data["model_sha256"] == file_sha256(bundled_model_path("sarl")) and data["commit"] == meta["commit"]
    assert data["20"] == meta["evaluation"]["20"] and data["stream"] == "test" and data["first_case"] == 0
    for extra, word in ((["--cases", "100"], "with [500] test cases"), (["--env-set", "compliance=0.5"], "--env-set"),
                        (["--policy", "l2b_sarl"], "is a sarl model")):
        args = ["eval", "--policy", "sarl", "--stored", *raw, *extra]
        if extra[0] == "--policy":
            args = ["eval", *extra, "--model", str(bundled_model_path("sarl")), "--stored", *raw]
        assert main(args) == 2
        err = capsys.readouterr().err
        assert word in err and "Traceback" not in err
