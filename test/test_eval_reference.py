"""The deployed robots still decide as they did when their reference tables were measured (docs/eval/deployed):
the first 12 test cases per N give the outcomes those tables record, case by case."""
import json
from pathlib import Path

import pytest

from l2b_nav.eval.batched import run_batch
from l2b_nav.eval.runner import episode_env
from l2b_nav.learn.planner import bundled_model_path, load_planner
from l2b_nav.provenance import file_sha256

REFERENCE = Path(__file__).resolve().parents[1] / "docs" / "eval" / "deployed"
CASES = 12


@pytest.mark.parametrize("policy, beta, table", [("l2b_sarl", 0.2, "l2b_sarl_beta0.2.json"),
                                                ("sarl", None, "sarl.json")])
def test_first_cases_give_the_reference_outcomes(policy, beta, table):
    ref = json.loads((REFERENCE / table).read_text())
    assert file_sha256(bundled_model_path(policy, beta)) == ref["model_sha256"]  # the model the table measured
    planner = load_planner(policy, beta)  # as the policy node deploys it
    for n in (5, 10, 15, 20):
        worlds = run_batch(planner, episode_env(planner, n), list(range(CASES)))
        assert [w.metrics.outcome for w in worlds] == ref[str(n)]["outcomes"][:CASES], f"N={n}"
