"""Bundled models: present, documented, loadable by name, and still good (regression guard)."""
import json

import pytest

from l2b_nav.eval.runner import episode_env, run_case
from l2b_nav.learn.planner import MODELS_DIR, ModelError, bundled_model_path, load_planner

BUNDLED = [("sarl", None, 9), ("l2b_sarl", 0.2, 17), ("l2b_sarl", 0.1, 17), ("l2b_sarl", 0.3, 17),
           ("l2b_sarl", 0.4, 17)]


@pytest.mark.parametrize("policy,beta,actions", BUNDLED)
def test_bundled_model_has_metadata(policy, beta, actions):
    path = bundled_model_path(policy, beta)
    assert path.parent == MODELS_DIR and path.is_file()
    meta = json.loads(path.with_suffix(".json").read_text())
    for key in ("config", "commit", "wall_time_s", "evaluation", "validation", "env", "feature_layout"):
        assert key in meta, key
    assert meta["policy"] == policy and meta["num_actions"] == actions
    assert set(meta["evaluation"]) >= {"5", "10", "15", "20"}
    assert meta["evaluation"]["20"]["cases"] == 500


@pytest.mark.parametrize("policy,beta,actions", BUNDLED)
def test_bundled_model_loads_by_name(policy, beta, actions):
    planner = load_planner(policy, beta)
    assert len(planner.actions) == actions
    assert planner.env_cfg.beep == (policy == "l2b_sarl")


@pytest.mark.parametrize("policy,beta,actions", [("l2b_sarl", 0.2, 25), ("sarl", None, 13)])
def test_bundled_unicycle_models(policy, beta, actions):
    """Issue 38: the differential-drive models load by name, see their heading, record the robot they cover and
    refuse another (learn.profile)."""
    from l2b_nav.learn import profile

    path = bundled_model_path(policy, beta, "unicycle")
    meta = json.loads(path.with_suffix(".json").read_text())
    assert meta["config"]["env"]["kinematics"] == "unicycle" and meta["evaluation"]["20"]["cases"] == 500
    planner = load_planner(policy, beta, kinematics="unicycle")
    assert len(planner.actions) == actions and planner.heading_feature and planner.env_cfg.unicycle
    assert meta["profile"] == {"kinematics": "unicycle", "robot_radius": [0.3, 0.3], "v_pref": [1.0, 1.0],
                               "omega_max": 2.0, "accel_max": 2.0, "angular_accel_max": 0.0}
    profile.check(meta, kinematics="unicycle", robot_radius=0.3, v_pref=1.0, omega_max=2.0, accel_max=2.0)
    with pytest.raises(ValueError, match="kinematics='holonomic'"):
        profile.check(meta, kinematics="holonomic")
    with pytest.raises(ValueError, match="does not cover this robot"):
        profile.check(load_planner(policy, beta).meta, kinematics="unicycle")  # holonomic: the paper's robot only


def test_unknown_beta_names_the_train_command():
    with pytest.raises(ModelError, match=r"l2b_sarl_beta0.35.pt does not exist.*--beta 0.35"):
        load_planner("l2b_sarl", 0.35)


def test_bundled_l2b_models_share_one_training_recipe():
    from l2b_nav.eval.paper import recipe_of

    recipes = [recipe_of(json.loads(bundled_model_path("l2b_sarl", b).with_suffix(".json").read_text())["config"],
                         "l2b_sarl") for b in (0.1, 0.2, 0.3, 0.4)]
    assert all(r == recipes[0] for r in recipes), "the bundled beta models were trained with different recipes"


def test_every_eval_json_under_docs_names_a_bundled_model_or_a_sweep_run():
    """Issue 13: a table in docs/ names the model it measured by sha256, and that model is a bundled file
    or a run of the committed sweep index, or a model docs/models_history.json says git history keeps (the orca
    baseline has no model file)."""
    from l2b_nav import PACKAGE_DIR
    from l2b_nav.provenance import file_sha256
    from l2b_nav.sim.metrics import density_rows

    docs = PACKAGE_DIR.parent / "docs"
    known = {file_sha256(p) for p in MODELS_DIR.glob("*.pt")}
    # models that left the package (issue 36) are named with where git history keeps them
    known |= {m["sha256"] for m in json.loads((docs / "models_history.json").read_text())["models"]}
    for index in docs.rglob("sweep.json"):
        known |= {r["model_sha256"] for r in json.loads(index.read_text())["runs"] if r.get("model_sha256")}
    bad = []
    for path in sorted(docs.rglob("*.json")):
        data = json.loads(path.read_text())
        if not isinstance(data, dict) or not (density_rows(data) or "worlds" in data):
            continue  # not an eval / robustness table (bench figures, sweep index, claims, trajectories)
        if data.get("policy") == "orca":
            continue
        if data.get("model_sha256") not in known:
            bad.append(f"{path.relative_to(docs)}: {data.get('model_sha256')}")
    assert not bad, bad


def test_l2b_regression_guard_at_n20():
    """20 fixed test cases at N = 20 with the exact evaluator: the bundled model must stay good."""
    planner = load_planner("l2b_sarl", 0.2, num_threads=1)
    cfg = episode_env(planner, 20)
    worlds = [run_case(planner, cfg, k) for k in range(20)]
    outcomes = [w.metrics.outcome for w in worlds]
    assert outcomes.count("success") >= 17, outcomes
    assert outcomes.count("timeout") <= 1, outcomes
    assert sum(w.metrics.beeps for w in worlds) > 0  # L2B-SARL still uses its path-clearing action


def test_bundled_l2b_model_is_the_robust_recipe_and_the_paper_world_model_stays():
    robust = load_planner("l2b_sarl", 0.2)
    assert robust.response_tracking and robust.response_feature
    assert robust.meta["config"]["env_mix"]  # trained in worlds where a beep may fail
    assert robust.env_cfg.compliance == 1.0 and robust.env_cfg.reaction == "evac"  # what it assumes
    assert robust.beep_outcomes and robust.compliance_prior == 0.5  # the bundled recipe since results.md §Y
    paper = load_planner("l2b_sarl", model_path=MODELS_DIR / "l2b_sarl_beta0.2_paperworld.pt")
    assert not paper.response_tracking and not paper.response_feature
    meta = json.loads((MODELS_DIR / "l2b_sarl_beta0.2_paperworld.json").read_text())
    assert meta["evaluation"]["20"]["cases"] == 500 and meta["commit"]
