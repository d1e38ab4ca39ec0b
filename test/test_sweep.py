"""`sweep`: the grid, its errors, and a 2-run smoke sweep on a local Ray that resumes without retraining."""
import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from l2b_nav.__main__ import VERBS, main
from l2b_nav.sweep.grid import (
    EvalPlan,
    RunSpec,
    expand_grid,
    file_sha256,
    reuse_final_evaluation,
    run_state,
    stage_command,
    stage_done,
    train_command,
)

# a few episodes of everything, short episodes (4 s), TD updates on (batch 16 < the demonstrations)
TINY = ["il_episodes=2", "il_epochs=1", "rl_episodes=2", "num_envs=2", "grad_steps_per_step=1", "batch_size=16",
        "val_cases=1", "val_densities=[5]", "final_eval_cases=0", "env.time_limit=4"]


def test_grid_is_policy_x_beta_x_seed_x_factor_and_sarl_ignores_beta():
    specs = expand_grid(["l2b_sarl", "sarl"], [0.1, 0.4], [0, 1], {"env.reaction": ["evac", "gaussian"]},
                        {"rl_episodes": 100})
    assert len(specs) == 2 * 2 * 2 + 1 * 2 * 2
    names = [s.name for s in specs]
    assert len(set(names)) == len(names)
    assert "l2b_sarl_b0.1_s1__env.reaction=gaussian" in names and "sarl_s0__env.reaction=evac" in names
    assert {s.beta for s in specs if s.policy == "sarl"} == {None}
    cmd = train_command(specs[0], Path("/r"), resume=True)
    assert cmd[-1] == "--resume" and "--beta" in cmd and "rl_episodes=100" in cmd and "env.reaction=evac" in cmd
    assert cmd[cmd.index("--workers") + 1] == "1"  # the final table stays on the point's one core
    assert train_command(specs[0], Path("/r"), resume=False, workers=2)[-1] != "--resume"


@pytest.mark.parametrize("factors, fixed, message", [
    ({"seed": [1, 2]}, {}, "grid axis"),
    ({}, {"beta": 0.3}, "grid axis"),
    ({"rl_episodes": 5}, {}, "YAML list"),
    ({"rl_episodes": [5]}, {"rl_episodes": 6}, "both as --set and as --factor"),
])
def test_grid_rejects_axes_in_set_and_bad_factors(factors, fixed, message):
    with pytest.raises(ValueError, match=message):
        expand_grid(["l2b_sarl"], [0.2], [0], factors, fixed)


@pytest.mark.parametrize("args, message", [
    (["--address", "my cluster"], "--address 'my cluster' is invalid"),
    (["--set", "no_such_key=1"], "no_such_key: unknown training parameter"),
    (["--factor", "env.no_such=[1,2]"], "env.no_such: unknown environment parameter"),
    (["--val-cases", "0"], "--val-cases 0 is invalid"),
    (["--humans", "60"], "--humans [60] is invalid"),
    (["--max-runs", "0"], "--max-runs 0 is invalid"),
    (["--bundle-keep", "old"], "--bundle-keep given without --bundle"),
    (["--bundle", "0.2", "--bundle-keep", "a/b"], "--bundle-keep 'a/b' is invalid"),
    (["--time-budget", "0"], "--time-budget 0.0 is invalid"),
])
def test_cli_errors_name_the_value(tmp_path, capsys, args, message):
    assert main(["sweep", "--out", str(tmp_path), "--dry-run", *args]) == 2
    assert message in capsys.readouterr().err


def test_robustness_flag_needs_the_verb(tmp_path, capsys, monkeypatch):
    monkeypatch.delitem(VERBS, "robustness", raising=False)
    assert main(["sweep", "--out", str(tmp_path), "--robustness", "--dry-run"]) == 2
    assert "no `python -m l2b_nav robustness` verb" in capsys.readouterr().err


def test_stage_commands_and_stale_evaluations(tmp_path):
    spec = RunSpec("sarl", None, 3)
    plan = EvalPlan(humans=[5, 20], val_cases=7, test_cases=9, robustness=True, robustness_args=["--cases", "4"],
                    workers=2)
    val = stage_command("val", spec, tmp_path, plan)
    assert val[3:] == ["eval", "--policy", "sarl", "--model", str(tmp_path / "model.pt"), "--stream", "val",
                       "--first-case", "2000", "--cases", "7", "--humans", "5", "20", "--workers", "2", "--json",
                       str(tmp_path / "val.json")]
    rob = stage_command("robustness", spec, tmp_path, plan)
    assert rob[3:5] == ["robustness", "--policy"] and rob[-2:] == ["--cases", "4"] and "--workers" in rob
    rows = {n: {"cases": 7} for n in ("5", "20")}
    (tmp_path / "val.json").write_text(json.dumps({**rows, "stream": "val", "first_case": 2000,
                                                   "model_sha256": "a" * 64}))
    assert stage_done("val", tmp_path, plan, "a" * 64)
    assert not stage_done("val", tmp_path, plan, "b" * 64)  # measured on another model file
    assert not stage_done("val", tmp_path, EvalPlan(humans=[5, 20], val_cases=8), "a" * 64)  # other cases
    assert not stage_done("test", tmp_path, plan, "a" * 64)  # missing
    # a robustness grid is done only with the planned stream, cases, densities and worlds
    same = ["--worlds", "evac_c0.5", "nobody_c0.0", "--cases", "4", "--humans", "5", "20"]
    grid_plan = EvalPlan(humans=[5, 20], robustness=True, robustness_args=same)
    rows = {n: {"cases": 4} for n in ("5", "20")}
    grid = {"stream": "test", "first_case": 0, "cases": 4, "model_sha256": "a" * 64, "beep_override": None,
            "compliance_prior": 1.0, "worlds": {
                "evac_c0.5": {"env_set": {"reaction": "evac", "compliance": 0.5}, **rows},
                "nobody_c0.0": {"env_set": {"reaction": "evac", "compliance": 0.0}, **rows}}}
    (tmp_path / "robustness.json").write_text(json.dumps(grid))
    assert stage_done("robustness", tmp_path, grid_plan, "a" * 64)
    def done(args):
        return stage_done("robustness", tmp_path, EvalPlan(robustness=True, robustness_args=args), "a" * 64)

    assert done([*same, "--humans", "20", "5", "5"])  # the same densities, given otherwise
    assert done([*same, "--compliance-prior", "1"])  # the knob at the value the grid ran with
    for other in (["--worlds", "bar", "--cases", "4", "--humans", "5", "20"],  # more worlds
                  [*same[:3], "--cases", "8", "--humans", "5", "20"],  # more cases
                  [*same, "--stream", "val"], [*same, "--first-case", "100"], [*same[:6], "5"],  # other cases, N
                  [*same, "--env-set", "escape_speed=1.0"], [*same, "--beep-override", "never"],
                  [*same, "--compliance-prior", "0.5"]):  # other worlds, settings
        assert not done(other), other
    with pytest.raises(ValueError, match="--robustness-args '--worlds nowhere' is invalid"):
        EvalPlan(robustness=True, robustness_args=["--worlds", "nowhere"]).stages()


def test_dry_run_lists_the_grid_and_runs_nothing(tmp_path, capsys):
    assert main(["sweep", "--out", str(tmp_path / "s"), "--beta", "0.1", "0.2", "--seeds", "0", "1", "2",
                 "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert "9 runs, 0 done" in out and "l2b_sarl_b0.2_s2" in out and "sarl_s1" in out
    assert not (tmp_path / "s").exists()


def _sweep(out, capsys):
    rc = main(["sweep", "--out", str(out), "--policy", "l2b_sarl", "sarl", "--beta", "0.2", "--seeds", "0",
               "--set", *TINY, "--humans", "5", "--val-cases", "2", "--test-cases", "2", "--num-cpus", "2",
               "--robustness", "--robustness-args=--cases 1 --humans 5 --worlds nobody_c0.0"])
    printed = capsys.readouterr().out
    assert rc == 0, printed
    return json.loads((out / "sweep.json").read_text()), printed


def test_smoke_sweep_on_local_ray_resumes_without_retraining(tmp_path, capsys):
    out = tmp_path / "sweep"
    plan = EvalPlan(humans=[5], val_cases=2, test_cases=2, robustness=True,
                    robustness_args=["--cases", "1", "--humans", "5", "--worlds", "nobody_c0.0"])
    index, _ = _sweep(out, capsys)
    names = ["l2b_sarl_b0.2_s0", "sarl_s0"]
    assert [r["name"] for r in index["runs"]] == names
    first = index["sessions"][-1]
    assert first["address"] == "local" and first["ray"]["resources"]["CPU"] == 2
    assert 0 < first["host_probe_s"]["start"] < 60 and 0 < first["host_probe_s"]["end"] < 60
    assert {n: r["status"] for n, r in first["results"].items()} == {n: "trained" for n in names}
    assert all(r["stages_cpu_s"]["train"] > 0 for r in first["results"].values())  # the training's own CPU time
    for run in index["runs"]:
        run_dir = out / run["dir"]
        assert run["state"] == "done" and run_state(run_dir, plan) == "done"
        assert run["model_sha256"] == file_sha256(run_dir / "model.pt")
        assert run["config"]["rl_episodes"] == 2 and run["config"]["env"] == {"time_limit": 4}
        assert run["commit"] and run["train_wall_time_s"] is not None and run["sweep_wall_time_s"] > 0
        for stage, stream, first_case in (("val", "val", 2000), ("test", "test", 0)):
            data = json.loads((run_dir / f"{stage}.json").read_text())
            assert data["stream"] == stream and data["first_case"] == first_case and data["5"]["cases"] == 2
            assert run["tables"][stage]["5"] == data["5"]
        robust = json.loads((run_dir / "robustness.json").read_text())
        assert list(robust["worlds"]) == ["nobody_c0.0"] and robust["model_sha256"] == run["model_sha256"]
    assert json.loads((out / "l2b_sarl_b0.2_s0" / "model.json").read_text())["beta"] == 0.2
    mtimes = {n: (out / n / "model.pt").stat().st_mtime_ns for n in names}

    # a second invocation: everything is finished, nothing is trained or evaluated again
    index, printed = _sweep(out, capsys)
    assert "2 runs, 2 done (skipped)" in printed
    assert index["sessions"][-1]["submitted"] == [] and index["sessions"][-1]["skipped"] == names
    assert {n: (out / n / "model.pt").stat().st_mtime_ns for n in names} == mtimes
    assert len(index["sessions"]) == 2

    # --reindex: the index follows the grid asked for, from the folders, without Ray or training
    def reindex(*policies):
        assert main(["sweep", "--out", str(out), "--policy", *policies, "--beta", "0.2", "--seeds", "0",
                     "--set", *TINY, "--humans", "5", "--val-cases", "2", "--test-cases", "2", "--robustness",
                     "--robustness-args=--cases 1 --humans 5 --worlds nobody_c0.0", "--reindex"]) == 0
        printed = capsys.readouterr()
        assert "Started a local Ray" not in printed.out + printed.err
        return json.loads((out / "sweep.json").read_text())

    assert [r["name"] for r in reindex("l2b_sarl")["runs"]] == names[:1]
    index = reindex("l2b_sarl", "sarl")
    assert [r["name"] for r in index["runs"]] == names and all(r["state"] == "done" for r in index["runs"])
    assert index["sessions"][-1]["reindex"] and index["sessions"][-1]["results"] == {}
    assert "ray" not in index["sessions"][-1] and "ray" in index["sessions"][0]  # Ray was not started
    assert {n: (out / n / "model.pt").stat().st_mtime_ns for n in names} == mtimes
    assert len(index["sessions"]) == 4

    # interrupted runs: one lost its model (training stopped after its checkpoint), one its test table
    l2b, sarl = out / names[0], out / names[1]
    (l2b / "model.pt").unlink()
    (l2b / "model.json").unlink()
    (sarl / "test.json").unlink()
    sarl_train_log = (sarl / "train.log").read_text()
    index, printed = _sweep(out, capsys)
    results = index["sessions"][-1]["results"]
    assert results[names[0]]["status"] == "resumed" and "train" in results[names[0]]["stages_s"]
    assert results[names[1]]["status"] == "evaluated" and set(results[names[1]]["stages_s"]) == {"test"}
    assert "--resume" in (l2b / "train.log").read_text() and f"resumed {l2b}" in (l2b / "train.log").read_text()
    assert (sarl / "train.log").read_text() == sarl_train_log  # SARL was not trained again
    assert (sarl / "model.pt").stat().st_mtime_ns == mtimes[names[1]]
    assert all(r["state"] == "done" for r in index["runs"])

    # publishing: the tables without the weights, and the bundling rule on the finished runs
    from l2b_nav.sweep import publish

    docs = tmp_path / "docs_sweep"
    models = tmp_path / "models"
    models.mkdir()
    written = publish.export(out, docs, models)
    assert (docs / "sweep.json").is_file() and (docs / names[0] / "test.json").is_file()
    # nothing bundled yet: the export keeps the weights of each group's chosen run (here both), checked
    assert sorted(p.parent.name for p in docs.rglob("*.pt")) == names and all(p.is_file() for p in written)
    assert file_sha256(docs / names[1] / "model.pt") == file_sha256(sarl / "model.pt")
    no_models = tmp_path / "no_models"
    no_models.mkdir()
    got = publish.restore(docs, tmp_path / "fresh", no_models)  # the export's own weights, sha256-checked
    assert got == {"restored": names, "archived": [], "present": [], "to_train": []}
    assert all(run_state(tmp_path / "fresh" / n, plan) == "done" for n in names)
    good = (docs / names[1] / "model.pt").read_bytes()
    (docs / names[1] / "model.pt").write_bytes(good[:-1] + bytes([good[-1] ^ 1]))  # one bit off
    with pytest.raises(RuntimeError, match="nothing copied"):
        publish.restore(docs, tmp_path / "bad", no_models)
    assert not list((tmp_path / "bad" / names[1]).glob("model.pt*"))  # no wrong weights to be taken as trained
    (docs / names[1] / "model.pt").write_bytes(good)
    (models / "l2b_sarl_beta0.2.pt").write_bytes(b"older weights")  # a bundled file the docs may name
    (models / "l2b_sarl_beta0.2.json").write_text("{}")
    chosen = publish.bundle(out, [0.2], models, tmp_path / "selection.json", keep="prev")["betas"]["0.2"]
    assert (models / "l2b_sarl_beta0.2_prev.pt").read_bytes() == b"older weights"  # kept, not overwritten
    assert (models / "l2b_sarl_beta0.2_prev.json").read_text() == "{}"
    assert chosen["replaced"] == {"model_sha256": file_sha256(models / "l2b_sarl_beta0.2_prev.pt"),
                                  "kept_as": "l2b_sarl_beta0.2_prev.pt"}
    (models / "l2b_sarl_beta0.2.pt").write_bytes(b"third")  # the suffix is taken by other weights: refused
    with pytest.raises(ValueError, match="holds other weights.*nothing was installed"):
        publish.bundle(out, [0.2], models, keep="prev")
    assert (models / "l2b_sarl_beta0.2.pt").read_bytes() == b"third"
    chosen = publish.bundle(out, [0.2], models, tmp_path / "selection.json")["betas"]["0.2"]  # not kept: warned
    assert "l2b_sarl_beta0.2.pt (sha256 " in capsys.readouterr().err and chosen["replaced"]["kept_as"] is None
    assert publish.bundle(out, [0.2], models)["betas"]["0.2"]["replaced"] is None  # the same weights: nothing replaced
    assert chosen["chosen"]["run"] == names[0] and len(chosen["candidates"]) == 1
    assert file_sha256(models / "l2b_sarl_beta0.2.pt") == file_sha256(l2b / "model.pt")
    assert json.loads((tmp_path / "selection.json").read_text())["betas"]["0.2"]["chosen"]["seed"] == 0
    with pytest.raises(ValueError, match="no finished L2B-SARL run at beta 0.3"):
        publish.bundle(out, [0.3], models)
    got = publish.bundle_sarl(out, models, tmp_path / "selection.json")["sarl"]  # the same rule for SARL
    assert got["chosen"]["run"] == names[1] and file_sha256(models / "sarl_sweep.pt") == file_sha256(sarl / "model.pt")
    assert json.loads((models / "sarl_sweep.json").read_text())["policy"] == "sarl"
    record = json.loads((tmp_path / "selection.json").read_text())  # both choices kept in one record
    assert record["sarl"]["chosen"]["run"] == names[1] and record["betas"]["0.2"]["chosen"]["run"] == names[0]
    publish.export(out, docs, models)  # both bundled now: the export drops its copies
    assert not list(docs.rglob("*.pt"))
    # the next session has no runs/: the export puts both runs back, and they count as done; the one whose
    # weights are neither bundled nor exported comes back archived (tables and sha256) and is never re-run
    (models / "l2b_sarl_beta0.2.pt").unlink()  # only the SARL run's weights stay bundled
    again = tmp_path / "sweep_again"
    got = publish.restore(docs, again, models)
    assert got == {"restored": [names[1]], "archived": [names[0]], "present": [], "to_train": []}
    assert file_sha256(again / names[1] / "model.pt") == file_sha256(sarl / "model.pt")
    assert not (again / names[0] / "model.pt").exists()
    assert run_state(again / names[1], plan) == "done" and run_state(again / names[0], plan) == "done"
    assert json.loads((again / "sweep.json").read_text())["sessions"] == index["sessions"]
    restored, printed = _sweep(again, capsys)
    assert "2 runs, 2 done (skipped)" in printed and restored["sessions"][-1]["submitted"] == []
    entry = {r["name"]: r for r in restored["runs"]}
    assert entry[names[0]]["weights"] == "archived" and entry[names[1]]["weights"] == "kept"
    assert entry[names[0]]["model_sha256"] == file_sha256(l2b / "model.pt") and entry[names[0]]["model"] is None
    assert entry[names[0]]["tables"]["test"] == index["runs"][0]["tables"]["test"]
    assert entry[names[0]]["config"] == index["runs"][0]["config"]  # from model.json: config.json is not exported
    before = sorted(p.name for p in models.iterdir())
    with pytest.raises(ValueError, match="whose weights this sweep folder does not have"):
        publish.bundle(again, [0.2], models)  # ranked with its score, but it cannot be installed
    assert sorted(p.name for p in models.iterdir()) == before  # nothing installed
    assert publish.restore(docs, again, models)["present"] == names  # a second restore leaves both alone
    publish.export(again, docs, models)  # the chosen run is archived here: warned, no copy to write
    assert "cannot be bundled from this export" in capsys.readouterr().err
    archive = tmp_path / "archive"
    shutil.copytree(again, archive)
    (archive / names[0] / "val.json").unlink()  # an archive short of a planned table is trained again
    assert run_state(archive / names[0], plan) == "new"
    shutil.copyfile(l2b / "model.pt", models / "l2b_sarl_beta0.2.pt")  # its weights bundled again: the archived
    assert publish.restore(docs, again, models)["restored"] == [names[0]]  # run gets them back
    assert run_state(again / names[0], plan) == "done" and not (again / names[0] / "archived.json").exists()
    part = tmp_path / "docs_part"  # an export of a sweep still under way: its unfinished run is left to train
    shutil.copytree(docs, part)
    part_index = json.loads((part / "sweep.json").read_text())
    part_index["runs"][1].update(state="resume", model_sha256=None)
    (part / "sweep.json").write_text(json.dumps(part_index))
    assert publish.restore(part, tmp_path / "third", models)["to_train"] == [names[1]]
    with pytest.raises(ValueError, match="is the sweep folder itself"):
        publish.restore(docs, docs, models)

    # a run trained by hand with a grid point's config (the precision may differ) is adopted, then only evaluated
    by_hand = tmp_path / "by_hand"
    shutil.copytree(l2b, by_hand)
    config = json.loads((by_hand / "config.json").read_text())
    (by_hand / "config.json").write_text(json.dumps({**config, "bf16_acting": not config["bf16_acting"]}))
    grid = ["--policy", "l2b_sarl", "sarl", "--beta", "0.2", "--seeds", "0", "--set", *TINY]
    adopting = tmp_path / "adopting"
    assert main(["sweep", "--out", str(adopting), *grid, "--adopt", str(by_hand)]) == 0
    assert f"adopted {by_hand} as {names[0]}" in capsys.readouterr().out
    assert file_sha256(adopting / names[0] / "model.pt") == file_sha256(l2b / "model.pt")
    assert run_state(adopting / names[0], plan) == "eval"  # trained, not yet evaluated
    record = json.loads((adopting / names[0] / "sweep_run.json").read_text())
    assert record["spec"]["policy"] == "l2b_sarl" and record["sessions"][0]["adopted_from"] == str(by_hand)
    index, printed = _sweep(adopting, capsys)  # the sweep evaluates the adopted run and trains only SARL
    results = index["sessions"][-1]["results"]
    assert results[names[0]]["status"] == "evaluated" and "train" not in results[names[0]]["stages_s"]
    assert results[names[1]]["status"] == "trained"
    assert file_sha256(adopting / names[0] / "model.pt") == file_sha256(l2b / "model.pt")
    assert [s["status"] for s in json.loads((adopting / names[0] / "sweep_run.json").read_text())["sessions"]] == [
        "adopted", "evaluated"]
    assert main(["sweep", "--out", str(adopting), *grid, "--adopt", str(by_hand)]) == 2
    assert "already has a run" in capsys.readouterr().err
    other = ["--policy", "l2b_sarl", "--beta", "0.2", "--seeds", "0", "--set", *TINY[:-1], "env.time_limit=5"]
    assert main(["sweep", "--out", str(tmp_path / "other"), *other, "--adopt", str(by_hand)]) == 2
    assert "nearest l2b_sarl_b0.2_s0, differing in ['env']" in capsys.readouterr().err
    assert main(["sweep", "--out", str(tmp_path / "other"), *other, "--adopt", str(tmp_path)]) == 2
    assert "no model.pt, model.json, config.json there" in capsys.readouterr().err
    # bf16_acting fixed to what this host's auto gave, which the by-hand run no longer has (either host kind)
    fixed = ["--policy", "l2b_sarl", "--beta", "0.2", "--seeds", "0", "--set", *TINY,
             f"bf16_acting={str(config['bf16_acting']).lower()}"]
    assert main(["sweep", "--out", str(tmp_path / "other"), *fixed, "--adopt", str(by_hand)]) == 2  # not auto:
    assert "differing in ['bf16_acting']" in capsys.readouterr().err  # the precision must then be equal too
    assert main(["sweep", "--out", str(tmp_path / "other"), *grid, "--adopt", str(by_hand), "--dry-run"]) == 2
    assert "without --dry-run" in capsys.readouterr().err
    empty = tmp_path / "no_sarl"
    empty.mkdir()
    (empty / "sweep.json").write_text(json.dumps({"runs": [r for r in index["runs"] if r["policy"] != "sarl"]}))
    with pytest.raises(ValueError, match="no finished SARL run"):
        publish.bundle_sarl(empty, models)


def test_a_changed_set_does_not_reuse_another_points_folder(tmp_path, capsys):
    run_dir = tmp_path / "l2b_sarl_b0.2_s0"
    run_dir.mkdir()
    (run_dir / "sweep_run.json").write_text(json.dumps(
        {"spec": RunSpec("l2b_sarl", 0.2, 0, {}, {"rl_episodes": 7}).to_dict()}))
    assert main(["sweep", "--out", str(tmp_path), "--policy", "l2b_sarl", "--beta", "0.2", "--seeds", "0",
                 "--set", "rl_episodes=8", "--dry-run"]) == 2
    assert "holds another grid point" in capsys.readouterr().err


def test_ray_stays_out_of_the_core_and_the_nodes():
    code = ("import sys, l2b_nav.sim, l2b_nav.learn.train, l2b_nav.eval.cli, l2b_nav.eval.report, "
            "l2b_nav.eval.paper, l2b_nav.sweep.grid, l2b_nav.ros.policy_node, l2b_nav.ros.crowd_sim_node; "
            "print(sorted(m for m in sys.modules if m == 'ray' or m.startswith('ray.')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"


def test_test_stage_reuses_trains_final_table_only_when_it_holds_the_planned_cases(tmp_path):
    row = {"success": 0.9, "collision": 0.1, "timeout": 0.0, "time": 11.0, "cases": 3}
    (tmp_path / "model.pt").write_bytes(b"weights")
    sha = file_sha256(tmp_path / "model.pt")
    (tmp_path / "model.json").write_text(json.dumps({
        "policy": "l2b_sarl", "beta": 0.2, "commit": "abc", "final_eval_s": 1.5,
        "evaluation": {"5": row, "10": {**row, "success": 0.8}, "score": 0.85}}))
    assert not reuse_final_evaluation(tmp_path, EvalPlan(humans=[5, 10], test_cases=4), sha)  # 3 cases, not 4
    assert not reuse_final_evaluation(tmp_path, EvalPlan(humans=[5, 10, 15], test_cases=3), sha)  # no N = 15
    assert not reuse_final_evaluation(tmp_path, EvalPlan(humans=[5, 10], test_cases=3, test_first_case=7), sha)
    assert not reuse_final_evaluation(tmp_path, EvalPlan(humans=[5, 10], test_cases=3), "another file's sha")
    assert not (tmp_path / "test.json").exists()
    plan = EvalPlan(humans=[5, 10], test_cases=3)
    assert reuse_final_evaluation(tmp_path, plan, sha)
    data = json.loads((tmp_path / "test.json").read_text())
    assert data["10"]["success"] == 0.8 and data["model_sha256"] == sha and data["commit"] == "abc"
    assert data["stream"] == "test" and data["first_case"] == 0 and "score" not in data
    assert stage_done("test", tmp_path, plan, sha) and not stage_done("test", tmp_path, plan, "other")


def test_grid_runs_seed_by_seed():
    specs = expand_grid(["l2b_sarl", "sarl"], [0.1, 0.4], [0, 1], {}, {})
    assert [s.name for s in specs] == ["l2b_sarl_b0.1_s0", "l2b_sarl_b0.4_s0", "sarl_s0",
                                       "l2b_sarl_b0.1_s1", "l2b_sarl_b0.4_s1", "sarl_s1"]


class _Clock:
    def __init__(self):
        self.now = 0.0

    def __call__(self):
        return self.now


class _FakeRay:
    """Just enough of Ray for ``run_on_ray``: each ``wait`` advances the clock by ``step`` seconds and
    finishes the run submitted first; its wall time is the time since it was submitted."""

    __version__ = "fake"

    class exceptions:
        RayError = RuntimeError

    def __init__(self, clock, step=100.0, cpus=2):
        self.clock, self.step, self.cpus, self.log, self.since = clock, step, cpus, [], {}

    def remote(self, **_):
        fake = self

        class Task:
            @staticmethod
            def remote(spec, run_dir, plan):
                fake.log.append((spec.name, fake.clock.now))
                fake.since[spec.name] = fake.clock.now
                return spec.name  # the object ref

        return lambda fn: Task

    def wait(self, refs, num_returns):
        self.clock.now += self.step
        return refs[:1], refs[1:]

    def get(self, ref):
        return {"name": ref, "status": "trained", "wall_time_s": self.clock.now - self.since[ref]}

    def cluster_resources(self):
        return {"CPU": float(self.cpus)}

    def nodes(self):
        return [{"Alive": True, "Resources": {"CPU": float(self.cpus)}}, {"Alive": False, "Resources": {"CPU": 8.0}}]

    def shutdown(self):
        pass


def test_time_budget_starts_only_runs_expected_to_finish_and_keeps_the_slots():
    from l2b_nav.sweep.cli import Admission, budget_slots, run_on_ray

    clock = _Clock()
    specs = expand_grid(["l2b_sarl", "sarl"], [0.1, 0.2], [0], {}, {})  # b0.1, b0.2, sarl
    points = [(s, Path("/nowhere") / s.name) for s in specs]
    expected = {"l2b_sarl_b0.1_s0": 150.0, "l2b_sarl_b0.2_s0": 150.0, "sarl_s0": 50.0}
    admit = Admission(None, 200.0, expected, t0=0.0, clock=clock)
    ray, seen = _FakeRay(clock), []
    left = run_on_ray(ray, points, EvalPlan(), lambda r: seen.append(r["name"]), admit, lambda: 1)
    # b0.1 starts at 0 s (150 <= 200); at 100 s b0.2 needs 150 > 100 left; SARL needs 50 <= 100: started;
    # at 200 s b0.2 is offered again and refused again
    assert ray.log == [("l2b_sarl_b0.1_s0", 0.0), ("sarl_s0", 100.0)]
    assert left == ["l2b_sarl_b0.2_s0"] and seen == ["l2b_sarl_b0.1_s0", "sarl_s0"]
    assert admit.reasons["l2b_sarl_b0.2_s0"] == ("expected 150 s, 0 s of --time-budget 200 s left; "
                                                 "a later call starts it")
    # two slots: both L2B-SARL runs start at once, SARL when the first ends
    clock, admit = _Clock(), None
    ray = _FakeRay(clock)
    assert run_on_ray(ray, points, EvalPlan(), lambda r: None, Admission(None, 1000.0, expected, 0.0, clock),
                      lambda: 2) == []
    assert ray.log == [("l2b_sarl_b0.1_s0", 0.0), ("l2b_sarl_b0.2_s0", 0.0), ("sarl_s0", 100.0)]
    assert budget_slots(ray, 1) == 2 and budget_slots(ray, 2) == 1 and budget_slots(ray, 4) == 1  # live nodes only
    # a run longer than the whole budget is never started, and says so
    never = Admission(None, 100.0, expected, t0=0.0, clock=_Clock())
    assert not never(specs[0]) and "more than the whole --time-budget 100 s" in never.reasons[specs[0].name]
    # without an estimate a run starts while time is left, never after
    late_clock = _Clock()
    late = Admission(None, 50.0, {}, t0=0.0, clock=late_clock)
    assert late(specs[0])
    late_clock.now = 60.0
    assert not late(specs[1]) and late.reasons[specs[1].name].startswith("no estimate, 0 s of")
    # --max-runs counts the runs started; no limits: everything is submitted at once
    capped = Admission(2, None, {}, t0=0.0, clock=clock)
    assert [capped(s) for s in specs] == [True, True, False]
    ray = _FakeRay(_Clock())
    assert run_on_ray(ray, points, EvalPlan(), lambda r: None) == []
    assert len({t for _, t in ray.log}) == 1 and len(ray.log) == 3


def test_a_run_this_call_trained_replaces_the_index_estimate_of_its_kind_for_runs_to_train():
    from l2b_nav.sweep.cli import Admission
    from l2b_nav.sweep.grid import run_kind

    kinds = {"a": run_kind("sarl", {}), "b": run_kind("sarl", {}), "c": run_kind("sarl", {}),
             "x": run_kind("sarl", {"rl_episodes": 10})}
    own = Admission(None, 10_000.0, {"b": 50.0, "c": 70.0, "x": 5.0}, t0=0.0, clock=_Clock(), kinds=kinds,
                    states={"b": "new", "c": "eval", "x": "new"})
    own.observe({"name": "zz", "status": "trained", "wall_time_s": 9000.0})  # not of this grid: no kind
    own.observe({"name": "a", "status": "resumed", "wall_time_s": 8000.0})  # part of a run only
    assert own.need("b") == 50.0
    for wall in (2000.0, 3000.0, 2500.0):
        own.observe({"name": "a", "status": "trained", "wall_time_s": wall})
    assert own.need("b") == 3000.0  # the longest of this call's
    assert own.need("c") == 70.0  # a run to evaluate only keeps the index's figure
    assert own.need("x") == 5.0  # another --factor level is another kind


def test_expected_wall_time_is_the_longest_of_the_kinds_latest_results():
    from l2b_nav.sweep.grid import expected_wall_s, run_kind

    def result(status, **stages):
        return {"status": status, "stages_s": stages}

    sessions = [{"results": {"a": result("trained", train=900.0, val=100.0), "s": result("trained", train=50.0)}},
                {"results": {"b": result("trained", train=2000.0, val=100.0, robustness=300.0),
                             "c": result("evaluated", val=200.0, robustness=600.0),
                             "d": result("failed", train=9000.0, val=9000.0),
                             "e": result("resumed", train=7000.0), "f": result("trained", train=8000.0)}}]
    l2b, sarl = run_kind("l2b_sarl", {}), run_kind("sarl", {})
    kinds = {"a": l2b, "b": l2b, "c": l2b, "d": l2b, "e": l2b, "f": run_kind("l2b_sarl", {"rl_episodes": 9}),
             "s": sarl}
    assert expected_wall_s(sessions, kinds, l2b, "new") == 2400.0  # 1000, 2400: trained runs of the kind only
    assert expected_wall_s(sessions, kinds, l2b, "resume") == 2400.0
    assert expected_wall_s(sessions, kinds, l2b, "eval") == 800.0  # 100, 400, 800 (not the failed 9000)
    assert expected_wall_s(sessions, kinds, sarl, "new") == 50.0
    many = [{"results": {"a": result("trained", train=t)}} for t in (5000.0, 100.0, 200.0, 300.0, 400.0)]
    assert expected_wall_s(many, kinds, l2b, "new") == 400.0  # the latest four only
    assert expected_wall_s(sessions, {}, sarl, "new") is None
    assert expected_wall_s([], kinds, sarl, "eval") is None


def test_time_budget_in_a_sweep_call_defers_what_would_not_finish(tmp_path, capsys, monkeypatch):
    """The CLI's wiring, with a fake Ray and clock: estimates from sweep.json, the slots of the live nodes,
    this call's own run replacing the index's figure, and the session record."""
    import types

    from l2b_nav.sweep import cli

    out = tmp_path / "sweep"
    out.mkdir()
    history = {"runs": [{"name": "l2b_sarl_b0.2_s9", "policy": "l2b_sarl", "factors": {}},
                        {"name": "sarl_s9", "policy": "sarl", "factors": {}}],
               "sessions": [{"results": {"l2b_sarl_b0.2_s9": {"status": "trained", "stages_s": {"train": 1000.0}},
                                         "sarl_s9": {"status": "trained", "stages_s": {"train": 300.0}}}}]}
    (out / "sweep.json").write_text(json.dumps(history))
    clock = _Clock()
    fake = _FakeRay(clock, step=1200.0)
    monkeypatch.setattr(cli, "time", types.SimpleNamespace(time=clock, strftime=lambda *a: "t", gmtime=lambda: 0))
    monkeypatch.setattr(cli, "start_ray", lambda address, num_cpus: fake)
    args = ["sweep", "--out", str(out), "--policy", "l2b_sarl", "sarl", "--beta", "0.2", "--seeds", "0", "1",
            "--time-budget", "1500"]
    assert main([*args, "--dry-run"]) == 0
    assert "l2b_sarl_b0.2_s1                         new (expected 1000 s)" in capsys.readouterr().out
    assert main(args) == 0
    printed = capsys.readouterr().out
    session = json.loads((out / "sweep.json").read_text())["sessions"][-1]
    # 0 s: b0.2 s0 (1000 s) and sarl s0 (300 s) fill the 2 live slots; 1200 s: b0.2 s0 took 1200 s, so
    # b0.2 s1 needs 1200 > 300 left, sarl s1 needs 300: started; after that nothing is left to start
    assert fake.log == [("l2b_sarl_b0.2_s0", 0.0), ("sarl_s0", 0.0), ("sarl_s1", 1200.0)]
    assert session["submitted"] == ["l2b_sarl_b0.2_s0", "sarl_s0", "sarl_s1"]
    assert list(session["deferred"]) == ["l2b_sarl_b0.2_s1"] and "expected 1200 s" in session["deferred"][
        "l2b_sarl_b0.2_s1"]
    assert session["limits"] == {"max_runs": None, "time_budget_s": 1500.0, "slots": 2,
                                 "expected_s": {"l2b_sarl_b0.2_s0": 1000.0, "sarl_s0": 300.0,
                                                "l2b_sarl_b0.2_s1": 1000.0, "sarl_s1": 300.0}}
    assert "deferred l2b_sarl_b0.2_s1: expected 1200 s" in printed and "; 1 deferred)" in printed
    assert "[1/2 started] l2b_sarl_b0.2_s0: trained" in printed
    # --max-runs without a budget: the first K at once, no slot limit
    fake.log.clear()
    assert main(["sweep", "--out", str(out), "--policy", "sarl", "--seeds", "5", "6", "7", "--max-runs", "2"]) == 0
    session = json.loads((out / "sweep.json").read_text())["sessions"][-1]
    assert [n for n, _ in fake.log] == ["sarl_s5", "sarl_s6"] and len({t for _, t in fake.log}) == 1
    assert session["deferred"] == {"sarl_s7": "--max-runs 2 started already; the next call starts it"}
    assert "slots" not in session["limits"]
    # --reindex trains nothing: the limits make no sense there
    assert main([*args, "--reindex"]) == 2
    assert "--reindex trains nothing" in capsys.readouterr().err
