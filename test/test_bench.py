"""Benchmarks run end to end and report what they claim to measure (figures are not asserted)."""
import json
import subprocess
import sys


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


def test_bench_train_td_step_times_the_shipped_and_the_reference_network():
    from l2b_nav.bench.train import td_step

    out = td_step(repeats=2, steps=2)
    assert out["shipped_ms"] > 0 and out["joint_reference_ms"] > 0 and out["speedup"] > 0
    assert [len(v) for v in out["runs"].values()] == [2, 2]
