"""``python -m l2b_nav robustness`` and the provenance of eval JSON (model sha256, commit)."""
from __future__ import annotations

import hashlib
import json

from l2b_nav.__main__ import main
from l2b_nav.eval.robustness import BAR_WORLDS, WORLDS, world_key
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
    assert (data["stall_window"], data["goal_tiebreak"]) == (2.0, 0.01)  # the deployed robot by default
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
    assert main(["robustness", "--policy", "l2b_sarl", "--stall-window", "-1", "--cases", "1"]) == 2
    assert "--stall-window=-1.0 is invalid" in capsys.readouterr().err
    assert main(["eval", "--policy", "sarl", "--stall-window", "100", "--cases", "1"]) == 2
    assert "--stall-window=100.0 is invalid" in capsys.readouterr().err
    # the bundled models' stored tables are of the learnt decision alone: --stored asks for the guards off
    assert main(["eval", "--policy", "l2b_sarl", "--stored"]) == 2
    assert "measured with --stall-window 0 --goal-tiebreak 0" in capsys.readouterr().err
    assert main(["eval", "--policy", "l2b_sarl", "--stored", "--stall-window", "0", "--goal-tiebreak", "0"]) == 0
    assert main(["robustness", "--policy", "l2b_sarl", "--goal-tiebreak", "1.5", "--cases", "1"]) == 2
    assert "--goal-tiebreak=1.5 is invalid" in capsys.readouterr().err
    assert main(["robustness", "--policy", "l2b_sarl", "--env-set", "beep=false", "--cases", "1"]) == 2
    assert "action set is fixed" in capsys.readouterr().err


def test_eval_json_names_the_model_by_sha256(tmp_path):
    out = tmp_path / "sarl.json"
    assert main(["eval", "--policy", "sarl", "--humans", "5", "--cases", "1", "--workers", "1",
                 "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    assert data["model_sha256"] == sha(bundled_model_path("sarl")) and data["commit"]
    assert main(["eval", "--policy", "sarl", "--humans", "5", "--cases", "1", "--workers", "1", "--stall-window", "2",
                 "--json", str(out)]) == 0
    assert json.loads(out.read_text())["stall_window"] == 2.0
    assert main(["eval", "--policy", "sarl", "--humans", "5", "--cases", "1", "--workers", "1", "--goal-tiebreak",
                 "0.01", "--json", str(out)]) == 0
    assert json.loads(out.read_text())["goal_tiebreak"] == 0.01
    assert data["5"]["crowd_delay"] == 0.0 and data["5"]["reactions"] == 0.0  # SARL never beeps


def test_eval_env_set_compliance_is_one_line(capsys):
    assert main(["eval", "--policy", "l2b_sarl", "--env-set", "compliance=1.5", "--cases", "1"]) == 2
    err = capsys.readouterr().err
    assert "compliance=1.5 is invalid" in err and err.count("\n") == 1


def _row(success, time=10.0, collision=None):
    collision = 1.0 - success if collision is None else collision
    return {"success": success, "collision": collision, "timeout": 1.0 - success - collision, "time": time,
            "beep_frequency": 0.1, "cases": 500, "crowd_delay": 0.1, "crowd_delay_ci95": [0.0, 0.2],
            "reactions": 1.0, "human_overlaps": 2.0}


def _grid(policy, rows):
    return {"policy": policy, "worlds": {w: {"env_set": WORLDS[w][0], **{n: r for n, r in per_n.items()}}
                                         for w, per_n in rows.items()}}


def test_robustness_bar_against_sarl():
    from l2b_nav.eval.robustness import bar_checks, grid_markdown

    sarl = _grid("sarl", {w: {"20": _row(0.93, 14.0), "15": _row(0.98, 13.0)} for w in BAR_WORLDS})
    good = _grid("l2b_sarl", {"evac_c1.0": {"20": _row(0.96, 12.0), "15": _row(0.99, 11.0)},
                              "evac_c0.5": {"20": _row(0.95), "15": _row(0.97)},
                              "steer_c1.0": {"20": _row(0.91), "15": _row(0.96)},
                              "nobody_c0.0": {"20": _row(0.92), "15": _row(0.99)}})
    checks = bar_checks(good, sarl)
    assert all(checks.values()), checks
    assert len(checks) == 2 * 4 + 2 + 2 * 2 + 2
    slow = _grid("l2b_sarl", {**{w: good["worlds"][w] for w in BAR_WORLDS},
                              "evac_c1.0": {"env_set": {}, "20": _row(0.96, 12.6), "15": _row(0.99, 11.0)}})
    assert not bar_checks(slow, sarl)["time@20@evac_c1.0<=sarl-1.5"]
    weak = _grid("l2b_sarl", {**{w: good["worlds"][w] for w in BAR_WORLDS},
                              "steer_c1.0": {"env_set": {}, "20": _row(0.90), "15": _row(0.96)}})
    assert not bar_checks(weak, sarl)["success@20@steer_c1.0>=sarl-0.02"]
    text = grid_markdown([weak, good, sarl], ["weak", "good", "sarl"], rank=True)
    assert "**steer_c1.0**" in text and "| good | 16/16 |" in text
    assert text.index("| good | 16/16") < text.index("| weak | 15/16")  # ranked by criteria missed


def test_world_only_env_set_changes_the_world_not_the_planner():
    from l2b_nav.eval.cli import _load_trained
    from l2b_nav.eval.runner import episode_env

    planner = _load_trained("l2b_sarl", 0.2, None, env_set={"reaction": "steer", "compliance": 0.5,
                                                             "time_limit": 30.0})
    assert planner.env_cfg.reaction == "evac" and planner.env_cfg.compliance == 1.0  # what it was trained on
    assert planner.env_cfg.time_limit == 30.0  # other keys still reach the planner
    world = episode_env(planner, 10)
    assert (world.reaction, world.compliance, world.time_limit, world.num_humans) == ("steer", 0.5, 30.0, 10)


def test_site_memory_grid_calibrates_on_validation_then_a_distrusted_site_is_the_robust_model(tmp_path, monkeypatch):
    """robustness --site-memory (eval.site): each world's calibration on validation cases gives the verdict the
    grid keeps; where nobody reacts the site is distrusted and every row equals the model's own grid."""
    from l2b_nav.eval import site as eval_site
    from l2b_nav.learn.planner import MODELS_DIR

    monkeypatch.setattr(eval_site, "CALIBRATION_CAP", 30)  # a short calibration for the test
    common = ["--policy", "l2b_sarl", "--worlds", "nobody_c0.0", "--humans", "10", "20", "--cases", "3",
              "--workers", "1"]
    site_json, plain_json = tmp_path / "site.json", tmp_path / "plain.json"
    assert main(["robustness", *common, "--site-memory", "--json", str(site_json)]) == 0
    assert main(["robustness", *common, "--json", str(plain_json)]) == 0
    site, plain = json.loads(site_json.read_text()), json.loads(plain_json.read_text())
    w = site["worlds"]["nobody_c0.0"]
    assert w["site"]["verdict"] == "distrusted" and w["site"]["responsive"] == 0 and w["site"]["observed"] >= 1
    assert 1 <= w["site"]["calibration_episodes"] <= 30 and w["site"]["calibration_first_case"] == 3000
    settings = site["site_memory"]
    assert settings["trusting_model_sha256"] == sha(MODELS_DIR / "l2b_sarl_beta0.2_paperworld.pt")
    assert (settings["site_trust"], settings["site_window"]) == (0.95, 250)
    assert (plain["stall_window"], plain["goal_tiebreak"]) == (2.0, 0.01)  # the deployed robot by default
    for n in ("10", "20"):
        mine, theirs = w[n], plain["worlds"]["nobody_c0.0"][n]
        assert {k: mine[k] for k in theirs} == theirs  # distrusted: the robust model alone, decision for decision


def test_site_memory_bad_combinations_are_one_line(capsys):
    assert main(["robustness", "--policy", "sarl", "--site-memory", "--cases", "1"]) == 2
    assert "--site-memory is invalid with this model" in capsys.readouterr().err
    assert main(["robustness", "--policy", "l2b_sarl", "--site-memory", "--stream", "val", "--first-case", "3100",
                 "--cases", "5"]) == 2
    assert "--calibration-first-case=3000 is invalid" in capsys.readouterr().err


def test_a_calibration_counts_what_its_episodes_cost_the_crowd():
    """eval.site.calibrate: its beeps, steps and overlapping pedestrian pairs are those of its episodes (an unknown
    site's robot, case after case from the first calibration case)."""
    from l2b_nav.eval.runner import episode_env, run_case
    from l2b_nav.eval.site import calibrate, site_robot
    from l2b_nav.learn.site import SiteMemory

    world = {"reaction": "evac", "compliance": 1.0}
    site = SiteMemory(trust=0.999)  # stays unknown over two episodes
    info = calibrate(site_robot("l2b_sarl", 0.2, None, "l2b_sarl_beta0.2_paperworld.pt", site, world, 2.0, 0.01),
                     site, [20], first_case=3000, cap=2)
    assert info["verdict"] == "unknown" and info["calibration_episodes"] == 2
    robot = site_robot("l2b_sarl", 0.2, None, "l2b_sarl_beta0.2_paperworld.pt", SiteMemory(trust=0.999), world,
                       2.0, 0.01)
    runs = [run_case(robot, episode_env(robot, 20), k, "val").metrics for k in (3000, 3001)]
    assert info["calibration_human_overlaps"] == sum(m.human_overlaps for m in runs) > 0
    assert info["calibration_beeps"] == sum(m.beeps for m in runs) and info["calibration_steps"] == sum(
        m.steps for m in runs)


def test_sensing_rows_change_what_the_robot_sees_only(tmp_path):
    out = tmp_path / "sense.json"
    names = ["range_4m", "noise_0.05", "misses_0.1", "sensing_all", "robot_visible"]
    assert main(["robustness", "--policy", "sarl", "--worlds", "evac_c1.0", *names, "--humans", "5", "--cases", "2",
                 "--stream", "val", "--workers", "1", "--json", str(out)]) == 0
    worlds = json.loads(out.read_text())["worlds"]
    assert worlds["sensing_all"]["env_set"] == {"reaction": "evac", "compliance": 1.0, "sensor_range": 4.0,
                                                "position_noise": 0.05, "miss_rate": 0.1}
    assert worlds["robot_visible"]["env_set"]["robot_visible"] is True
    assert not any("note" in worlds[n] for n in names)  # another world for SARL too: not the paper world's episodes
    assert len({world_key(WORLDS[n][0], beeps=False) for n in ["evac_c1.0", *names]}) == 6


def test_robot_loop_rows_run_the_node_loop_with_their_latency(tmp_path, capsys):
    out, ref = tmp_path / "grid.json", tmp_path / "eval.json"
    assert main(["robustness", "--policy", "l2b_sarl", "--worlds", "latency_0.25", "evac_c1.0", "--humans", "5",
                 "--cases", "3", "--stream", "val", "--workers", "1", "--json", str(out)]) == 0
    assert main(["eval", "--policy", "l2b_sarl", "--loop", "robot", "--latency", "0.25", "--humans", "5",
                 "--cases", "3", "--stream", "val", "--workers", "1", "--json", str(ref)]) == 0
    worlds, alone = json.loads(out.read_text())["worlds"], json.loads(ref.read_text())
    assert (worlds["latency_0.25"]["loop"], worlds["latency_0.25"]["latency"]) == ("robot", 0.25)
    assert worlds["evac_c1.0"]["loop"] == "lockstep" and "latency" not in worlds["evac_c1.0"]
    assert worlds["latency_0.25"]["5"]["outcomes"] == alone["5"]["outcomes"]
    assert worlds["latency_0.25"]["5"]["time"] == alone["5"]["time"]
    capsys.readouterr()
    assert main(["robustness", "--policy", "l2b_sarl", "--worlds", "latency_0.1", "--site-memory", "--cases",
                 "1"]) == 2
    assert "--site-memory runs lockstep only" in capsys.readouterr().err
