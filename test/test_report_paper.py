"""`report --paper`: provenance rules, the claim verdicts, and the whole report from a sweep folder
and from a folder of eval JSON naming the bundled models."""
import json

import pytest

from l2b_nav.__main__ import main
from l2b_nav.eval.claims import CROWD_DELAY_FLOOR, claims, verdict
from l2b_nav.eval.reference import PAPER
from l2b_nav.eval.sources import Record, best, group, load_source
from l2b_nav.eval.stats import compare_means, compare_rates, stat
from l2b_nav.learn.planner import MODELS_DIR, bundled_model_path
from l2b_nav.sim.metrics import wilson
from l2b_nav.sweep.grid import file_sha256

NS = ["5", "10", "15", "20"]


def _row(success, collision=None, timeout=0.0, time=10.0, beep=0.1, cases=500, path=9.0, crowd=None):
    collision = 1.0 - success - timeout if collision is None else collision
    row = {"success": success, "collision": collision, "timeout": timeout, "time": time, "beep_frequency": beep,
           "discomfort_frequency": 0.05, "min_separation": 0.2, "path_length": path, "cases": cases}
    if crowd is not None:
        row.update({"crowd_delay": crowd, "crowd_delay_ci95": [crowd - 0.2, crowd + 0.2], "human_overlaps": 2 * crowd,
                    "reactions": 10 * crowd})
    return row


def _rec(policy, beta, rows, seed="seed 0"):
    return Record(policy=policy, beta=beta, world="paper", stream="test", rows=rows, sha="0" * 64, source="x.json",
                  provenance="test", seed=seed)


def test_verdict_and_rate_comparison():
    assert verdict(0.05, True, 1) == "reproduced"
    assert verdict(-0.05, True, 1) == "reversed"
    assert verdict(0.05, False, 1) == "not reproduced"
    assert verdict(None, False, 1) == "not measured"
    low = [_rec("l2b_sarl", 0.2, {n: _row(0.97, timeout=0.0) for n in NS})]
    high = [_rec("sarl", None, {n: _row(0.85, timeout=0.1) for n in NS})]
    c = compare_rates(high, low, ["15", "20"], "timeout")
    assert c["diff"] == pytest.approx(0.1) and c["significant"] and "z test (1000 vs 1000" in c["test"]
    small = [_rec("sarl", None, {n: _row(0.97, timeout=0.002, cases=500) for n in NS})]
    assert not compare_rates(small, low, ["15"], "timeout")["significant"]  # 1 timeout in 500: noise


def test_seed_statistics_use_the_spread_over_seeds():
    recs = [_rec("l2b_sarl", 0.2, {"20": _row(s)}, f"seed {i}") for i, s in enumerate([0.90, 0.92, 0.94, 0.96])]
    s = stat(recs, "20", "success")
    assert s["mean"] == pytest.approx(0.93) and s["k"] == 4 and s["cases"] == 2000
    assert s["ci"][0] < 0.90 < 0.96 < s["ci"][1]  # t interval over 4 seeds is wider than their range here
    one = stat(recs[:1], "20", "success")
    assert one["ci"] == wilson(0.90, 500)  # one seed: Wilson on its 500 cases
    two = stat([_rec("l2b_sarl", 0.2, {"20": _row(s)}, f"seed {i}") for i, s in enumerate([0.95, 0.99])], "20",
               "success")
    assert two["ci"][1] == 1.0 and two["ci"][0] < 0.95  # t over 2 seeds would pass 1: a rate stays in [0, 1]
    other = [_rec("l2b_sarl", 0.1, {"20": _row(s)}, f"seed {i}") for i, s in enumerate([0.80, 0.81, 0.79, 0.80])]
    c = compare_rates(other, recs, ["20"], "success")
    assert c["significant"] and c["diff"] == pytest.approx(-0.13) and "Welch" in c["test"]


def test_mean_comparison_over_seeds_from_row_intervals_and_untested():
    def recs(beta, delays, half=0.2):
        return [_rec("l2b_sarl", beta, {n: {**_row(0.95, crowd=d), "crowd_delay_ci95": [d - half, d + half]}
                                        for n in NS}, f"seed {i}") for i, d in enumerate(delays)]

    c = compare_means(recs(0.1, [0.50, 0.55, 0.60]), recs(0.4, [0.10, 0.12, 0.08]), NS, "crowd_delay")
    assert c["diff"] == pytest.approx(0.45) and c["significant"] and "Welch" in c["test"]
    noisy = compare_means(recs(0.1, [0.0, 1.0]), recs(0.4, [0.2, 0.3]), NS, "crowd_delay")
    assert not noisy["significant"]  # the seeds disagree more than the means differ
    one = compare_means(recs(0.1, [0.30]), recs(0.4, [0.10]), NS, "crowd_delay")
    # one seed each: se of a row 0.2 / 1.96, of the mean over 4 rows half that; 0.2 > 1.96 * sqrt(2) * 0.051
    assert one["significant"] and "intervals" in one["test"]
    assert not compare_means(recs(0.1, [0.30], half=2.0), recs(0.4, [0.10], half=2.0), NS, "crowd_delay")[
        "significant"]
    bare = [_rec("l2b_sarl", 0.1, {n: _row(0.95, crowd=0.3) for n in NS})]
    for r in bare:
        for row in r.rows.values():
            del row["crowd_delay_ci95"]
    untested = compare_means(bare, recs(0.4, [0.1]), NS, "crowd_delay")
    assert untested["diff"] == pytest.approx(0.2) and untested["significant"] is None


def test_crowd_flow_claim_needs_a_difference_above_the_floor():
    def verdict_of(lo, hi, half):
        recs = [_rec("sarl", None, {n: _row(0.95) for n in NS})]
        for beta, d in ((0.1, lo), (0.4, hi)):
            recs += [_rec("l2b_sarl", beta, {n: {**_row(0.95, crowd=d + 0.001 * i), "crowd_delay_ci95":
                                                 [d - half, d + half]} for n in NS}, f"seed {i}") for i in range(3)]
        found = {c["claim"]: c for c in claims(recs, [0.1, 0.4], [])}
        return found["Frequent path clearing harms the crowd flow (Sec. III)"]["verdict"]

    assert verdict_of(0.5, 0.1, 0.05) == "reproduced"
    assert verdict_of(0.1, 0.5, 0.05) == "reversed"
    # significant over seeds (they agree to 1 ms) but smaller than the floor: no harm to speak of
    assert verdict_of(0.1 + CROWD_DELAY_FLOOR / 2, 0.1, 0.05) == "not reproduced"
    assert verdict_of(-0.00, -0.01, 0.01) == "not reproduced"  # two near-zero delays, as the shipped sweep measured


def test_claims_follow_the_data():
    def world(sarl_timeout, beeps):
        l2b = {n: _row(0.95, timeout=0.0, time=10.0, beep=b, path=9.0) for n, b in zip(NS, beeps)}
        sarl = {n: _row(0.95 - sarl_timeout, timeout=sarl_timeout, time=10.5, beep=0.0, path=11.0) for n in NS}
        return [_rec("l2b_sarl", 0.2, l2b), _rec("sarl", None, sarl)]

    paper_like = {c["claim"]: c for c in claims(world(0.1, [0.05, 0.1, 0.2, 0.15]), [0.2], [])}
    assert paper_like["SARL times out in crowds; L2B-SARL's timeout rate is extremely low"]["verdict"] == "reproduced"
    shape = "Beep frequency is not monotonic in N: it rises from N=5 to 15 and is lower at N=20, for every β"
    assert paper_like[shape]["verdict"] == "reproduced"
    assert paper_like["Navigation time of successful episodes is comparable"]["verdict"] == "reproduced"
    roundabout = "SARL's paths are roundabout in crowds (N=15, 20), L2B-SARL goes through"
    assert paper_like[roundabout]["verdict"] == "reproduced"
    rising = {c["claim"]: c for c in claims(world(0.0, [0.05, 0.1, 0.2, 0.3]), [0.2], [])}
    assert rising[shape]["verdict"] == "reversed"
    assert rising["SARL times out in crowds; L2B-SARL's timeout rate is extremely low"]["verdict"] == "not reproduced"


def _eval_json(policy, beta, rows, model, **extra):
    return {**rows, "policy": policy, "beta": beta, "model": str(model), "beep_override": None,
            "lookahead": "predictor", "env_set": [], "stream": "test", "first_case": 0, **extra}


def _tables(success20, beep20, crowd=None):
    return {n: _row(0.97 if n != "20" else success20, timeout=0.0, time=9.0, beep=b, crowd=crowd)
            for n, b in zip(NS, [0.05, 0.1, 0.2, beep20])}


def test_provenance_rules(tmp_path):
    model = bundled_model_path("sarl")
    meta = json.loads(model.with_suffix(".json").read_text())
    own = {n: meta["evaluation"][n] for n in meta["evaluation"] if n.isdigit()}
    (tmp_path / "own_table.json").write_text(json.dumps(_eval_json("sarl", None, own, model)))
    (tmp_path / "hashed.json").write_text(json.dumps(_eval_json("sarl", None, _tables(0.9, 0.0), model,
                                                                model_sha256="ab" * 32)))
    (tmp_path / "unverified.json").write_text(json.dumps(_eval_json("sarl", None, _tables(0.9, 0.0), model)))
    (tmp_path / "ablation.json").write_text(json.dumps(_eval_json("l2b_sarl", 0.2, _tables(0.9, 0.3), model,
                                                                  model_sha256="ab" * 32, beep_override="never")))
    (tmp_path / "orca.json").write_text(json.dumps(_eval_json("orca", None, _tables(0.9, 0.0), "")))
    records, excluded, _ = load_source(tmp_path)
    used = {r.source: r for r in records}
    assert set(used) == {"own_table.json", "hashed.json"}
    assert used["own_table.json"].sha == file_sha256(model) and used["own_table.json"].model_path == model.resolve()
    assert used["hashed.json"].model_path is None  # no file here has that sha256: no trajectories from it
    why = dict(excluded)
    assert "names no model_sha256" in why["unverified.json"] and "--beep-override never" in why["ablation.json"]
    assert "baseline" in why["orca.json"]
    with pytest.raises(ValueError, match="does not exist"):
        load_source(tmp_path / "nope")


def test_paper_report_from_eval_json_of_the_bundled_models(tmp_path, capsys):
    src, out = tmp_path / "eval", tmp_path / "report"
    src.mkdir()
    for name, policy, beta, s20, b20, crowd in (("l2b_0.1", "l2b_sarl", 0.1, 0.90, 0.35, 3.0),
                                                ("l2b_0.2", "l2b_sarl", 0.2, 0.96, 0.30, 2.0),
                                                ("l2b_0.4", "l2b_sarl", 0.4, 0.97, 0.25, 1.0),
                                                ("sarl", "sarl", None, 0.80, 0.0, None)):
        model = bundled_model_path(policy, beta)
        (src / f"{name}.json").write_text(json.dumps(_eval_json(policy, beta, _tables(s20, b20, crowd), model,
                                                                model_sha256=file_sha256(model), commit="abc")))
    assert main(["report", "--paper", str(src), "--out", str(out), "--scan-cases", "2", "--search-cases", "1"]) == 0
    assert {p.name for p in out.iterdir()} == {"README.md", "claims.json", "trajectories.json", "fig4_beta.png",
                                               "fig5_trajectories.png", "fig6_apc.png", "crowd_cost.png"}
    page = (out / "README.md").read_text()
    paper20 = " / ".join(f"{v:g}" for v in PAPER["l2b_sarl"]["20"])
    lo, hi = wilson(0.96, 500)
    assert f"| L2B-SARL β=0.2 | 20 | 0.960 ({lo:.3f}–{hi:.3f}) |" in page and paper20 in page
    assert page.count("**reproduced**") + page.count("**not reproduced**") + page.count("**reversed**") >= 10
    found = {c["claim"]: c for c in json.loads((out / "claims.json").read_text())}
    assert found["Frequent path clearing harms the crowd flow (Sec. III)"]["verdict"] == "reproduced"  # 3.0 vs 1.0 s
    assert found["At N=20, success decreases as β becomes lower"]["verdict"] == "reproduced"  # 0.90 vs 0.97
    traj = json.loads((out / "trajectories.json").read_text())
    fig5 = [e for e in traj["episodes"] if e["figure"] == "fig5"]
    assert [(e["N"], e["policy"]) for e in fig5] == [(n, p) for n in (5, 10, 15, 20) for p in ("l2b_sarl", "sarl")]
    for a, b in zip(fig5[::2], fig5[1::2]):
        assert a["case"] == b["case"] and a["model_sha256"] == file_sha256(bundled_model_path("l2b_sarl", 0.2))
        assert b["model_sha256"] == file_sha256(bundled_model_path("sarl")) and b["beeps"] == 0
    fig6 = [e for e in traj["episodes"] if e["figure"].startswith("fig6")]
    assert [e["figure"] for e in fig6] == ["fig6a", "fig6b"] and fig6[1]["beta"] == 0.2 and len(traj["scan"]) == 4
    assert fig6[0]["beep_fraction"] == max(e["beep_fraction"] for e in traj["scan"]
                                           if fig6[0]["outcome"] != "collision" or e["outcome"] == "collision")
    assert all(len(e["trajectory"]) == e["steps"] + 1 for e in fig5 + fig6)


def _sweep_run(folder, beta, seed, sha, test_tables, **index):
    """One L2B-SARL run folder of a sweep (its test.json) and its entry for sweep.json (``index``: more keys)."""
    name = f"l2b_sarl_b{beta:g}_s{seed}"
    (folder / name).mkdir()
    (folder / name / "test.json").write_text(json.dumps(_eval_json("l2b_sarl", beta, test_tables, "m.pt")))
    return {"name": name, "dir": name, "seed": seed, "state": "done", "model_sha256": sha, **index}


def test_paper_report_from_a_sweep_folder_without_model_files(tmp_path, capsys):
    runs = []
    for beta in (0.1, 0.2):
        for seed in range(4):
            tables = _tables(0.9 + 0.01 * seed + (0.04 if beta == 0.2 else 0.0), 0.3)
            sha = f"{round(beta * 10)}{seed:063d}"  # one model per run
            runs.append(_sweep_run(tmp_path, beta, seed, sha, tables, tables={"val": {n: _row(0.9) for n in NS}}))
    (tmp_path / "sweep.json").write_text(json.dumps({"format": 1, "runs": runs}))
    out = tmp_path / "report"
    assert main(["report", "--paper", str(tmp_path), "--out", str(out)]) == 0
    page = (out / "README.md").read_text()
    assert "| 0.2 | 4 |" in page and "| 0.1 | 4 |" in page  # Fig. 4 table: four seeds per beta
    assert "Fig. 5 needs the model files" in page and not (out / "fig5_trajectories.png").exists()
    found = {c["claim"]: c for c in json.loads((out / "claims.json").read_text())}
    assert "Welch t over seeds (4 vs 4)" in found["At N=20, success decreases as β becomes lower"]["evidence"]
    assert found["At N=20, success decreases as β becomes lower"]["verdict"] == "reproduced"


def test_a_sweep_run_finds_its_weights_beside_its_table(tmp_path):
    """A sweep run folder keeps its weights as <run>/model.pt; its test.json names the path the sweep wrote
    (runs/..., elsewhere once the folder is copied or moved). The figures must find the file beside the table."""
    run_dir = tmp_path / "l2b_sarl_b0.2_s0"
    run_dir.mkdir()
    (run_dir / "model.pt").write_bytes(b"the weights of a sweep run")  # found by its sha256, not loaded here
    sha = file_sha256(run_dir / "model.pt")
    table = _eval_json("l2b_sarl", 0.2, _tables(0.9, 0.3), "/gone/runs/sweep/l2b_sarl_b0.2_s0/model.pt")
    (run_dir / "test.json").write_text(json.dumps(table))
    run = {"name": run_dir.name, "dir": run_dir.name, "seed": 0, "state": "done", "model_sha256": sha}
    (tmp_path / "sweep.json").write_text(json.dumps({"format": 1, "runs": [run]}))
    records, _, _ = load_source(tmp_path)
    assert records[0].model_path == (run_dir / "model.pt").resolve()
    (run_dir / "model.pt").write_bytes(b"other weights")  # not the file the table measured: not used
    assert load_source(tmp_path)[0][0].model_path is None


def test_report_without_files_or_paper_is_an_error(capsys):
    assert main(["report"]) == 2
    assert "--paper SRC" in capsys.readouterr().err


def test_models_of_another_training_recipe_are_not_pooled_as_seeds(tmp_path):
    robust, paperworld = bundled_model_path("l2b_sarl", 0.2), MODELS_DIR / "l2b_sarl_beta0.2_paperworld.pt"
    for name, model in (("robust.json", robust), ("paperworld.json", paperworld)):
        (tmp_path / name).write_text(json.dumps(_eval_json("l2b_sarl", 0.2, _tables(0.9, 0.3), model,
                                                           model_sha256=file_sha256(model))))
    records, excluded, _ = load_source(tmp_path)
    assert [r.source for r in records] == ["robust.json"]  # the bundled default's recipe
    why = dict(excluded)["paperworld.json"]
    assert "another training recipe" in why and "env_mix" in why and "seed" not in why


def test_figures_show_the_seed_the_bundling_rule_picks(tmp_path):
    """Fig. 5 / 6 use best(): the run with the best *training* validation score, the rule of
    ``sweep --bundle`` (not the sweep's own 200-case val stage, which may rank seeds otherwise)."""
    runs = [_sweep_run(tmp_path, 0.2, seed, f"{seed:064d}", _tables(0.9, 0.3),
                       training_validation={n: _row(training) for n in NS},
                       tables={"val": {n: _row(stage) for n in NS}})
            for seed, (training, stage) in enumerate(((0.80, 0.95), (0.90, 0.85), (0.85, 0.90)))]
    (tmp_path / "sweep.json").write_text(json.dumps({"format": 1, "runs": runs}))
    records, _, _ = load_source(tmp_path)
    for r in records:
        r.model_path = tmp_path / "m.pt"  # as if every model file were here
    assert best(group(records, "l2b_sarl", 0.2)).seed == "seed 1"


def test_a_figure_without_its_model_file_names_the_retired_file_and_the_commit_that_keeps_it():
    from l2b_nav.eval.model_lookup import MODELS_DIR as LOOKUP_DIR
    from l2b_nav.eval.model_lookup import RETIRED_AT, RETIRED_MODELS, missing_model
    from l2b_nav.eval.paper import why_no_model

    assert LOOKUP_DIR == MODELS_DIR
    retired = {v: k for k, v in RETIRED_MODELS.items()}["l2b_sarl_beta0.2_fast.pt"]
    assert not (MODELS_DIR / "l2b_sarl_beta0.2_fast.pt").exists() or file_sha256(
        MODELS_DIR / "l2b_sarl_beta0.2_fast.pt") == retired
    shipped = {file_sha256(p): p.name for p in MODELS_DIR.glob("*.pt")}
    assert all(shipped.get(sha) in (None, name) for sha, name in RETIRED_MODELS.items())  # found, not retired
    history = MODELS_DIR.parent.parent / "docs" / "models_history.json"  # the docs' list of the same files
    if history.is_file():
        models = json.loads(history.read_text())["models"]
        listed = {m["sha256"]: m["file"] for m in models  # the files git history keeps (not a never-bundled one)
                  if m["file"].endswith(".pt") and m["where"].startswith(f"git show {RETIRED_AT}:")}
        assert RETIRED_MODELS == {sha: f for sha, f in listed.items() if sha not in shipped}
    text = missing_model(retired, "runs/b0.2/test.json")
    assert f"l2b_sarl_beta0.2_fast.pt (sha256 {retired}" in text and "runs/b0.2/test.json" in text
    assert f"git show {RETIRED_AT}:l2b_nav/models/l2b_sarl_beta0.2_fast.pt" in text and RETIRED_AT == "efec798"
    assert missing_model("c" * 64, "x.json") == f"no file here has sha256 {'c' * 64} (the model of x.json)"
    # the note names the model the figure would show: the best training validation score of the group
    recs = [_rec("l2b_sarl", 0.2, {}, "seed 0"), _rec("l2b_sarl", 0.2, {}, "seed 1")]
    recs[1].sha, recs[1].val_score, recs[0].val_score = retired, 0.9, 0.5
    note = why_no_model("Fig. 5 needs the model files", [recs, []])
    assert note.startswith("Fig. 5 needs the model files; not found here: L2B-SARL β=0.2: l2b_sarl_beta0.2_fast.pt")
    recs[0].model_path = MODELS_DIR / "l2b_sarl_beta0.2.pt"  # a file here: nothing missing in that group
    assert why_no_model("Fig. 5", [recs]) == "Fig. 5; not found here."
