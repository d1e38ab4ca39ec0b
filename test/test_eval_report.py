"""`report`: Markdown tables beside the paper and the quality-bar ranking used to select runs."""
import json

from l2b_nav.__main__ import main
from l2b_nav.eval.report import PAPER, bar_checks, markdown, ranking


def _result(success=0.97, collision=0.01, timeout=0.0, time_scale=1.0):
    rows = {n: {"success": success, "collision": collision, "timeout": timeout, "time": time_scale * p[3],
                "beep_frequency": 0.1, "discomfort_frequency": 0.05, "cases": 200}
            for n, p in PAPER["l2b_sarl"].items()}
    return {**rows, "policy": "l2b_sarl", "beta": 0.2}


def test_bar_checks_each_criterion_at_each_density():
    assert all(bar_checks(_result()).values()) and len(bar_checks(_result())) == 16
    slow = bar_checks(_result(time_scale=1.11))
    assert [k for k, ok in slow.items() if not ok] == ["time@20", "time@15", "time@10", "time@5"]
    weak = _result()
    weak["20"] = {**weak["20"], "success": 0.94, "collision": 0.1, "timeout": 0.02}
    assert {k for k, ok in bar_checks(weak).items() if not ok} == {"success@20", "collision@20", "timeout@20"}


def test_ranking_puts_the_run_meeting_more_criteria_first():
    text = ranking([_result(success=0.94), _result(), _result(time_scale=0.9)], ["weak", "good", "fast"])
    order = [line.split("|")[1].strip() for line in text.splitlines()[2:]]
    assert order == ["fast", "good", "weak"]  # equal criteria: the higher score (faster) first
    assert "| weak | 12/16 |" in text and "success@5" in text


def test_markdown_and_cli(tmp_path, capsys):
    assert "| l2b_sarl | 0.2 | 20 | 0.970" in markdown([_result()])
    path = tmp_path / "run.json"
    path.write_text(json.dumps(_result()))
    assert main(["report", "--rank", str(path)]) == 0
    assert f"| {path} | 16/16 |" in capsys.readouterr().out
