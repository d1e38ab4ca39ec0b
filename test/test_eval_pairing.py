"""eval.pairing / ``report --pair``: tables of the same model, world, guards and N pair case by case."""
import json

import pytest

from l2b_nav.__main__ import main
from l2b_nav.eval.pairing import load, pair, world_name

GUARDS = {"stall_window": 2.0, "goal_tiebreak": 0.01}


def _eval(outcomes: dict, sha="aa", env_set=(), **extra) -> dict:
    """An ``eval --json`` file: per N its outcomes."""
    rows = {str(n): {"success": o.count("success") / len(o), "outcomes": o} for n, o in outcomes.items()}
    return {**rows, "model_sha256": sha, "env_set": list(env_set), "stream": "test", "first_case": 0,
            **GUARDS, **extra}


def _grid(worlds: dict, sha="aa") -> dict:
    """A ``robustness --json`` file: per world its env changes and per N its outcomes."""
    return {"model_sha256": sha, "stream": "test", "first_case": 0, **GUARDS,
            "worlds": {name: {"env_set": env, **{str(n): {"outcomes": o} for n, o in rows.items()}}
                       for name, (env, rows) in worlds.items()}}


def test_world_names_are_the_grids():
    assert world_name({}) == "evac_c1.0"
    assert world_name({"compliance": 0.0}) == "nobody_c0.0"
    assert world_name({"reaction": "steer", "compliance": 0.5}) == "steer_c0.5"


def test_an_eval_file_pairs_with_the_grid_world_of_the_same_env_and_counts_discordant_cases(tmp_path):
    ok, bad = ["success"] * 40, ["collision"] * 40
    (tmp_path / "before").mkdir()
    (tmp_path / "before" / "a.json").write_text(json.dumps(_eval({20: ok}, env_set=["compliance=0.5"])))
    (tmp_path / "before" / "b.json").write_text(json.dumps(_eval({20: ok, 10: ok})))
    (tmp_path / "before" / "other_guards.json").write_text(json.dumps(_eval({5: ok}, stall_window=0.0)))
    after = _grid({"evac_c0.5": ({"reaction": "evac", "compliance": 0.5}, {20: ok[:30] + bad[:10]}),
                   "evac_c1.0": ({"reaction": "evac", "compliance": 1.0}, {20: ok, 10: ok, 5: ok})})
    (tmp_path / "after.json").write_text(json.dumps(after))
    rows = pair(load(tmp_path / "before"), load(tmp_path / "after.json"))
    got = {(r["world"], r["n"]): (r["b10"], r["b01"], r["significant"]) for r in rows}
    # N = 5 of the other guards does not pair; 10 lost cases of 40 is a significant fall
    assert got == {("evac_c0.5", 20): (10, 0, True), ("evac_c1.0", 10): (0, 0, False),
                   ("evac_c1.0", 20): (0, 0, False)}
    out = tmp_path / "pairing.md"
    assert main(["report", "--pair", str(tmp_path / "before"), str(tmp_path / "after.json"), "--out", str(out)]) == 1
    text = out.read_text()
    assert "| evac_c0.5 | 20 | 40 | 1.000 | 0.750 | 30 | 10 (10 / 0) |" in text
    assert "3 tables paired; 1 with a significant fall in success." in text


def test_pairs_need_the_same_cases_and_a_table_with_outcomes(tmp_path):
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    a.write_text(json.dumps(_eval({20: ["success"] * 5})))
    b.write_text(json.dumps(_eval({20: ["success"] * 6})))
    with pytest.raises(ValueError, match="5 cases before against 6 after"):
        pair(load(a), load(b))
    b.write_text(json.dumps({"20": {"success": 1.0}}))
    with pytest.raises(ValueError, match="no table with per-case outcomes"):
        load(b)
