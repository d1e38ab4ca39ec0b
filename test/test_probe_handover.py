"""scripts/probe_handover.py's clock and evidence modes (docs/results.md §AC): at the limits they are the
robots they lie between, and what they record is consistent."""
import importlib.util
import json
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "probe_handover.py"


@pytest.fixture(scope="module")
def probe():
    spec = importlib.util.spec_from_file_location("probe_handover", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _run(probe, tmp_path, monkeypatch, *argv) -> dict:
    out = tmp_path / f"{argv[1]}_{len(list(tmp_path.iterdir()))}.json"
    common = ["--worlds", "evac_c1.0", "evac_c0.5", "--humans", "10", "--cases", "3", "--workers", "1"]
    monkeypatch.setattr(sys, "argv", ["probe_handover.py", *argv, *common, "--json", str(out)])
    assert probe.main() == 0
    return json.loads(out.read_text())["worlds"]


def _metrics(row: dict) -> dict:
    return {k: row[k] for k in ("success", "collision", "timeout", "time", "beep_frequency", "human_overlaps")}


def test_told_the_world_at_0_s_is_the_oracle_and_trusting_until_0_s_is_the_robust_model(probe, tmp_path,
                                                                                         monkeypatch):
    oracle = _run(probe, tmp_path, monkeypatch, "--mode", "oracle")
    known = _run(probe, tmp_path, monkeypatch, "--mode", "known_at", "--at", "0")
    never = _run(probe, tmp_path, monkeypatch, "--mode", "trust_until", "--at", "0")
    for world in ("evac_c1.0", "evac_c0.5"):
        assert _metrics(known[world]["10"]) == _metrics(oracle[world]["10"])
    assert _metrics(never["evac_c0.5"]["10"]) == _metrics(oracle["evac_c0.5"]["10"])  # the robust model alone
    assert known["evac_c1.0"]["10"]["handed_over"] == 1.0 and known["evac_c0.5"]["10"]["handed_over"] == 0.0
    assert never["evac_c1.0"]["10"]["handed_over"] == 0.0
    # the paper-world model from the first step beeps more than the robust model
    assert oracle["evac_c1.0"]["10"]["beep_frequency"] > never["evac_c1.0"]["10"]["beep_frequency"]
    # and drives further in the first second, at most v_pref (1 m/s) times 1 s
    ahead = [oracle[w]["10"]["progress_1s_mean"] for w in ("evac_c1.0", "evac_c0.5")]
    assert 1.0 + 1e-9 >= ahead[0] > ahead[1] > -1.0


def test_evidence_records_answers_in_order_and_never_hands_over(probe, tmp_path, monkeypatch):
    from l2b_nav.eval.runner import episode_env, run_case

    robot = probe.Probe({"reaction": "evac", "compliance": 1.0}, "evidence", 2, probe.PAPER_MODEL, False)
    answered = 0
    for case in range(2000, 2004):
        run_case(robot, episode_env(robot, 20), case, "val")
        extra = robot.episode_extra()
        times = [t for t, _ in extra["answers"]]
        assert extra["handed_over"] is None and robot.handover.state == "judging"  # never handed over
        assert times == sorted(times) and len(times) <= probe.EVIDENCE_ANSWERS
        assert all(0.0 <= r <= 1.0 for _, r in extra["answers"])
        assert extra["first_reach"] is None or not times or extra["first_reach"] <= times[0]
        answered += len(times)
    assert answered > 0  # probing beeps reach pedestrians at N = 20
    worlds = _run(probe, tmp_path, monkeypatch, "--mode", "evidence")
    for world in worlds.values():
        answers = world["10"]["answers"]
        for k in range(1, probe.EVIDENCE_ANSWERS + 1):
            a = answers[str(k)]
            assert a["all_trusted"] <= a["answered"] and (k == 1 or a["answered"] <= answers[str(k - 1)]["answered"])
            if a["time_median"] is not None:
                assert a["time_quartiles"][0] <= a["time_median"] <= a["time_quartiles"][1]


@pytest.mark.parametrize("argv", [["--mode", "probe", "--at", "1"], ["--mode", "known_at"],
                                  ["--mode", "trust_until", "--at", "-1"]])
def test_at_goes_with_the_clock_modes_only(probe, monkeypatch, capsys, argv):
    monkeypatch.setattr(sys, "argv", ["probe_handover.py", *argv, "--json", "x.json"])
    with pytest.raises(SystemExit) as e:
        probe.main()
    assert e.value.code == 2 and "--at" in capsys.readouterr().err
