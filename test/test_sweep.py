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
    (["--bundle-record", "choice.json"], "--bundle-record given without --bundle"),
    (["--bundle", "1.5"], "--bundle [1.5] is invalid"),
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
    for other in (["--worlds", "bar", "--cases", "4", "--humans", "5", "20"],  # more worlds
                  [*same[:3], "--cases", "8", "--humans", "5", "20"],  # more cases
                  [*same, "--stream", "val"], [*same, "--first-case", "100"], [*same[:6], "5"],  # other cases, N
                  [*same, "--env-set", "escape_speed=1.0"]):  # other worlds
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

    # bundling: the rule on the finished runs installs the chosen weights, sha256-checked
    from l2b_nav.sweep import bundle

    models = tmp_path / "models"
    models.mkdir()
    (models / "l2b_sarl_beta0.2.pt").write_bytes(b"older weights")  # a bundled file the docs may name
    (models / "l2b_sarl_beta0.2.json").write_text("{}")
    older = file_sha256(models / "l2b_sarl_beta0.2.pt")
    chosen = bundle.bundle(out, [0.2], models, tmp_path / "selection.json")["betas"]["0.2"]
    assert "l2b_sarl_beta0.2.pt (sha256 " in capsys.readouterr().err  # other weights replaced: warned
    assert chosen["replaced"] == {"model_sha256": older}
    assert bundle.bundle(out, [0.2], models)["betas"]["0.2"]["replaced"] is None  # the same weights: nothing replaced
    assert chosen["chosen"]["run"] == names[0] and len(chosen["candidates"]) == 1
    assert file_sha256(models / "l2b_sarl_beta0.2.pt") == file_sha256(l2b / "model.pt")
    assert json.loads((models / "l2b_sarl_beta0.2.json").read_text())["beta"] == 0.2
    assert json.loads((tmp_path / "selection.json").read_text())["betas"]["0.2"]["chosen"]["seed"] == 0
    with pytest.raises(ValueError, match="no finished L2B-SARL run at beta 0.3"):
        bundle.bundle(out, [0.3], models)
    got = bundle.bundle_sarl(out, models, tmp_path / "selection.json")["sarl"]  # the same rule for SARL
    assert got["chosen"]["run"] == names[1] and file_sha256(models / "sarl_sweep.pt") == file_sha256(sarl / "model.pt")
    assert json.loads((models / "sarl_sweep.json").read_text())["policy"] == "sarl"
    record = json.loads((tmp_path / "selection.json").read_text())  # both choices kept in one record
    assert record["sarl"]["chosen"]["run"] == names[1] and record["betas"]["0.2"]["chosen"]["run"] == names[0]
    empty = tmp_path / "no_sarl"
    empty.mkdir()
    (empty / "sweep.json").write_text(json.dumps({"runs": [r for r in index["runs"] if r["policy"] != "sarl"]}))
    with pytest.raises(ValueError, match="no finished SARL run"):
        bundle.bundle_sarl(empty, models)
    bad = tmp_path / "bad_copy"  # weights that are not the ones the index names are never installed
    shutil.copytree(l2b, bad / names[0])
    (bad / names[0] / "model.pt").write_bytes(b"other weights")
    before = (models / "l2b_sarl_beta0.2.pt").read_bytes()
    with pytest.raises(RuntimeError, match="nothing copied"):
        bundle._install(bad, chosen["chosen"], models / "l2b_sarl_beta0.2.pt")
    assert (models / "l2b_sarl_beta0.2.pt").read_bytes() == before and not list(models.glob("*.tmp"))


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


def test_run_on_ray_submits_every_point_and_records_a_dead_worker_as_failed():
    from l2b_nav.sweep.cli import run_on_ray

    clock = _Clock()
    ray = _FakeRay(clock)
    specs = expand_grid(["l2b_sarl", "sarl"], [0.1, 0.2], [0], {}, {})  # b0.1, b0.2, sarl
    points = [(s, Path("/nowhere") / s.name) for s in specs]
    got = []
    run_on_ray(ray, points, EvalPlan(), got.append)
    assert ray.log == [(s.name, 0.0) for s in specs]  # all at once: Ray schedules them
    assert [r["name"] for r in got] == [s.name for s in specs] and all(r["status"] == "trained" for r in got)

    def dead(ref):
        raise ray.exceptions.RayError("worker killed")

    ray.get = dead
    got.clear()
    run_on_ray(ray, points[:1], EvalPlan(), got.append)
    assert got == [{"name": specs[0].name, "status": "failed", "error": "Ray task failed: worker killed",
                    "wall_time_s": None}]
