"""Benchmarks run end to end and report what they claim to measure (figures are not asserted)."""
import json
import subprocess
import sys

import pytest


def test_bench_planner_quick_times_both_settings(tmp_path):
    out = tmp_path / "planner.json"
    proc = subprocess.run([sys.executable, "-m", "l2b_nav", "bench", "planner", "--quick", "--repeats", "1",
                           "--json", str(out)], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    figures = json.loads(out.read_text())["scores_us"]
    assert sorted(figures) == ["B1_N20", "B1_N5", "B32_N20", "B32_N5"]
    for row in figures.values():
        assert row["off_us"] > 0 and row["on_us"] > 0 and 0 < row["clip_only_us"] < row["on_us"]
        assert abs(row["ratio"] - row["on_us"] / row["off_us"]) < 2e-3  # one run: the ratio of the two (3 decimals)
    assert "on/off" in proc.stdout
    decide = json.loads(out.read_text())["decide_us"]
    assert sorted(decide) == ["N20", "N5"]
    for row in decide.values():
        assert row["tracking_off_us"] > 0 and row["tracking_on_us"] > 0
    assert "response tracking off / on" in proc.stdout
    idle = json.loads(out.read_text())["decide_idle"]
    assert idle["humans"] == 20 and idle["decisions_per_run"] == 12 and idle["after_idle"]["idle_s"] == 0.25
    for mode in ("back_to_back", "after_idle"):
        assert 0 < idle[mode]["p50_ms"] <= idle[mode]["p99_ms"] <= idle[mode]["max_ms"]
        assert len(idle["runs"][mode]) == 1
    assert abs(idle["p50_ratio"] - idle["after_idle"]["p50_ms"] / idle["back_to_back"]["p50_ms"]) < 1e-9
    assert "after 0.25 s idle" in proc.stdout
    outcomes = json.loads(out.read_text())["decide_outcomes"]
    from l2b_nav.learn.planner import load_planner

    assert outcomes["decisions_per_run"] == 12
    assert outcomes["model_setting"] is load_planner("l2b_sarl", 0.2).beep_outcomes  # the bundled model's own
    for mode in ("off", "on"):
        assert 0 < outcomes[mode]["p50_ms"] <= outcomes[mode]["p99_ms"] <= outcomes[mode]["max_ms"]
    assert abs(outcomes["p50_ratio"] - outcomes["on"]["p50_ms"] / outcomes["off"]["p50_ms"]) < 1e-9
    assert "beep_outcomes off / on" in proc.stdout
    site = json.loads(out.read_text())["decide_site"]
    assert site["decisions_per_run"] == 12 and site["trusting_model"] == "l2b_sarl_beta0.2_paperworld.pt"
    for mode in ("alone", "unknown", "trusted", "distrusted"):
        assert 0 < site[mode]["p50_ms"] <= site[mode]["p99_ms"] <= site[mode]["max_ms"]
        assert len(site["runs"][mode]) == 1
        if mode != "alone":
            assert abs(site[mode]["p50_ratio"] - site[mode]["p50_ms"] / site["alone"]["p50_ms"]) < 1e-9
    assert "site distrusted" in proc.stdout
    from l2b_nav.learn.planner import bundled_model_path
    from l2b_nav.provenance import file_sha256

    assert json.loads(out.read_text())["model_sha256"] == file_sha256(bundled_model_path("l2b_sarl", 0.2))


def test_bench_outcomes_restores_the_models_setting_and_model_is_checked(tmp_path):
    """``run_outcomes`` toggles beep_outcomes run by run and leaves the model's own setting; ``--model`` names
    a file for planner / ros only, with a one-line error otherwise."""
    from l2b_nav.bench import planner as bench
    from l2b_nav.learn.planner import load_planner

    planner = load_planner("l2b_sarl", 0.2)
    planner.beep_outcomes = True
    states = bench._episode_states(planner, 5, 4)
    out = bench.run_outcomes(planner, 2, states)
    assert planner.beep_outcomes is True and out["model_setting"] is True
    assert len(out["runs"]["off"]) == len(out["runs"]["on"]) == 2
    for argv, message in ((["sim", "--model", "x.pt"], "--model is invalid for bench sim"),
                          (["planner", "--model", str(tmp_path / "none.pt")], "is not a file")):
        proc = subprocess.run([sys.executable, "-m", "l2b_nav", "bench", *argv], capture_output=True, text=True,
                              timeout=120)
        assert proc.returncode != 0 and message in proc.stderr and "Traceback" not in proc.stderr


def test_idle_decisions_follow_the_planners_own_episode(monkeypatch):
    """The idle benchmark replays the planner's own episode: its first state is case 0's start, and the
    sleep before each decision is the requested one."""
    from l2b_nav.bench import planner as bench
    from l2b_nav.eval.runner import episode_env
    from l2b_nav.learn.planner import load_planner
    from l2b_nav.sim.scenario import case_rng, circle_crossing
    from l2b_nav.sim.world import World

    planner = load_planner("l2b_sarl", 0.2)
    states = bench._episode_states(planner, 5, 7)
    start = World(episode_env(planner, 5), circle_crossing(episode_env(planner, 5), case_rng("test", 0)))
    assert len(states) == 7 and states[0][2] == 0.0 and states[1][2] == planner.env_cfg.time_step
    assert (states[0][0] == start.robot_state()).all() and (states[0][1] == start.human_states()).all()
    slept = []
    monkeypatch.setattr(bench.time, "sleep", slept.append)
    lat = bench._decide_latencies_ms(planner, states, 0.25)
    assert slept == [0.25] * 7 and len(lat) == 7 and min(lat) > 0


def test_bench_train_td_step_times_the_shipped_and_the_reference_network():
    from l2b_nav.bench.train import td_step

    out = td_step(repeats=2, steps=2)
    assert out["shipped_ms"] > 0 and out["joint_reference_ms"] > 0 and out["speedup"] > 0
    assert out["packed_ms"] > 0 and out["packed_speedup"] > 0
    assert out["large_batch_ms"] > 0 and out["large_batch_speedup"] > 0
    assert out["large_batch_fp32_ms"] > 0 and out["large_batch_fp32_speedup"] > 0
    assert {k: len(v) for k, v in out["runs"].items()} == {"shipped": 2, "packed": 2, "joint_reference": 2,
                                                           "large_batch": 2, "large_batch_fp32": 2}


def test_bench_train_variants_differ_only_in_what_they_compare():
    """The fp32 large-batch loop is the bf16 one with both bf16 switches off, so their ratio is the precision's."""
    from l2b_nav.bench.train import LOOPS

    bf16, fp32 = LOOPS["large_batch"], LOOPS["large_batch_fp32"]
    assert {k for k in bf16 if bf16[k] != fp32[k]} == {"bf16_learning", "bf16_acting"}
    assert bf16["bf16_learning"] and not fp32["bf16_learning"] and not fp32["bf16_acting"]


def test_bench_sim_times_a_baseline_tree_in_the_same_run(tmp_path):
    """``--baseline TREE`` (here today's tree itself) adds the tree's commit, medians and today / baseline per N;
    a folder without l2b_nav is refused in one line."""
    from pathlib import Path

    from l2b_nav.bench import sim

    tree = Path(sim.__file__).resolve().parents[2]
    result = sim.run(repeats=1, quick=True, baseline=tree)
    out = result["baseline"]
    assert out["tree"] == str(tree) and set(out["ratio_step_only"]) == {"5", "10", "15", "20"}
    for n, floor in result["rvo_floor_per_s"].items():  # RVO2's calls alone are faster than any whole step
        assert floor > result["step_only_per_s"][n] and floor > out["step_only_per_s"][n]
        assert abs(out["ratio_floor_over_step_only"][n] - floor / out["step_only_per_s"][n]) < 0.1
    assert out["commit"] == sim.tree_commit(tree) and all(v > 0 for v in out["step_only_per_s"].values())
    proc = subprocess.run([sys.executable, "-m", "l2b_nav", "bench", "sim", "--baseline", str(tmp_path)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode != 0 and "is invalid: expected a source tree" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_bench_eval_times_a_baseline_tree_and_checks_it_gives_the_same_table():
    """``bench eval --baseline TREE`` (here today's tree itself): both trees' wall times, their ratio, and whether
    the tables agree; the table is the deployed robot's (success of a fixed set of cases)."""
    from pathlib import Path

    from l2b_nav.bench import eval as bench_eval

    tree = Path(bench_eval.__file__).resolve().parents[2]
    out = bench_eval.run(repeats=1, quick=True, baseline=tree)
    assert out["episodes"] == 40 and set(out["table"]) == {"5", "10", "15", "20"}
    assert out["baseline"]["same_table"] and out["baseline"]["speedup"] > 0 and out["wall_s"] > 0
    assert all(0.0 <= row["success"] <= 1.0 for row in out["table"].values())
    loop = out["robot_loop"]  # the same eval in the policy node's robot loop, timed against lockstep
    assert loop["flags"] == ["--loop", "robot", "--latency", "0.1"] and loop["ratio"] > 0
    assert set(loop["table"]) == {"5", "10", "15", "20"}
    proc = subprocess.run([sys.executable, "-m", "l2b_nav", "bench", "train", "--baseline", str(tree)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode != 0 and "only bench sim, eval and ros compare trees" in proc.stderr


@pytest.mark.parametrize("flag", ["--faults", "--match"])
def test_bench_faults_and_match_are_for_bench_ros_only(flag):
    """``--faults`` and ``--match`` name bench ros's own runs; elsewhere (or with --baseline, or together) one clear
    line, exit status 2."""
    for args in (["sim", flag], ["ros", flag, "--baseline", "."], ["ros", "--faults", "--match"]):
        proc = subprocess.run([sys.executable, "-m", "l2b_nav", "bench", *args], capture_output=True, text=True,
                              timeout=120)
        assert proc.returncode != 0 and flag in proc.stderr and "Traceback" not in proc.stderr, proc.stderr
