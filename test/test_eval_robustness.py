"""``python -m l2b_nav robustness`` and the provenance of eval JSON (model sha256, commit)."""
from __future__ import annotations

import hashlib
import json

from l2b_nav.__main__ import main
from l2b_nav.eval.robustness import BAR_WORLDS, WORLDS, resolve_worlds, world_key
from l2b_nav.learn.planner import bundled_model_path


def sha(path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_robustness_grid_json(tmp_path):
    out = tmp_path / "grid.json"
    assert main(["robustness", "--policy", "l2b_sarl", "--worlds", "evac_c1.0", "nobody_c0.0", "--humans", "5",
                 "--cases", "2", "--stream", "val", "--workers", "1", "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    model = bundled_model_path("l2b_sarl", 0.2)
    assert data["model_sha256"] == sha(model) and data["commit"]
    assert list(data["worlds"]) == ["evac_c1.0", "nobody_c0.0"]
    for name, world in data["worlds"].items():
        assert world["env_set"] == WORLDS[name][0]
        row = world["5"]
        assert row["cases"] == 2 and {"crowd_delay", "human_overlaps", "reactions", "success_ci95"} <= set(row)
    assert data["worlds"]["nobody_c0.0"]["5"]["reactions"] == 0.0  # nobody reacts to a beep
    assert data["worlds"]["nobody_c0.0"]["5"]["crowd_delay"] == 0.0  # so the crowd is never delayed


def test_a_policy_without_beeps_meets_one_world_in_all(tmp_path):
    out = tmp_path / "sarl.json"
    assert main(["robustness", "--policy", "sarl", "--worlds", "bar", "--humans", "5", "--cases", "1",
                 "--workers", "1", "--json", str(out)]) == 0
    worlds = json.loads(out.read_text())["worlds"]
    assert list(worlds) == BAR_WORLDS
    assert all("same episodes as evac_c1.0" in worlds[n]["note"] for n in BAR_WORLDS[1:])
    assert world_key({"compliance": 0.5, "escape_speed": 1.0}, beeps=False) == ()
    assert world_key({"compliance": 0.5}, beeps=True) != world_key({"compliance": 1.0}, beeps=True)


def test_robustness_rejects_bad_values(capsys):
    assert main(["robustness", "--policy", "sarl", "--worlds", "rainy"]) == 2
    assert "--worlds rainy is invalid" in capsys.readouterr().err
    assert main(["robustness", "--policy", "l2b_sarl", "--compliance-prior", "1.5", "--cases", "1"]) == 2
    assert "--compliance-prior=1.5" in capsys.readouterr().err
    assert main(["robustness", "--policy", "l2b_sarl", "--env-set", "beep=false", "--cases", "1"]) == 2
    assert "--beep-override never" in capsys.readouterr().err
    assert resolve_worlds(["bar", "evac_c1.0", "gaussian_c1.0"]) == BAR_WORLDS + ["gaussian_c1.0"]


def test_eval_json_names_the_model_by_sha256(tmp_path):
    out = tmp_path / "sarl.json"
    assert main(["eval", "--policy", "sarl", "--humans", "5", "--cases", "1", "--workers", "1",
                 "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    assert data["model_sha256"] == sha(bundled_model_path("sarl")) and data["commit"]
    assert data["5"]["crowd_delay"] == 0.0 and data["5"]["reactions"] == 0.0  # SARL never beeps


def test_eval_env_set_compliance_is_one_line(capsys):
    assert main(["eval", "--policy", "l2b_sarl", "--env-set", "compliance=1.5", "--cases", "1"]) == 2
    err = capsys.readouterr().err
    assert "compliance=1.5 is invalid" in err and err.count("\n") == 1
