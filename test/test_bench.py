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
