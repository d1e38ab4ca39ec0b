"""Imitation learning, an RL smoke run, model files and evaluation determinism."""
import dataclasses
import json

import numpy as np
import pytest
import torch

from l2b_nav.eval.cli import evaluate_planner
from l2b_nav.learn.network import ValueNetwork
from l2b_nav.learn.planner import ModelError, Planner, load_planner
from l2b_nav.learn.train import (
    TrainConfig,
    collect_demonstrations,
    demonstration_states,
    discounted_values,
    fit_values,
    train,
)

SMOKE = dict(policy="l2b_sarl", il_episodes=6, il_densities=[5], il_epochs=2, rl_episodes=12, num_envs=4,
             curriculum=[[0.0, [5]]], val_every=6, val_cases=2, val_densities=[5], checkpoint_every=6,
             final_eval_cases=2, final_eval_densities=[5], batch_size=16)

# the paper's world alone, beep-trusting lookahead (config/train_paperworld.yaml)
PAPER_WORLD = dict(env_mix=[], response_tracking=False)


def test_discounted_values():
    assert discounted_values([0.0, 0.0, 1.0], 0.5) == pytest.approx([0.25, 0.5, 1.0])


def test_imitation_reduces_the_loss():
    cfg = TrainConfig(**{**SMOKE, "il_episodes": 8})
    env_cfg = cfg.env_config()
    planner = Planner(ValueNetwork(), env_cfg)
    robots, humans, values, outcomes = collect_demonstrations(cfg, env_cfg, planner.discount)
    assert len(values) > 50 and len(outcomes) == 8
    torch.manual_seed(0)
    states = demonstration_states(robots, humans, 5)
    losses = fit_values(ValueNetwork(), states, values, 6, 0.01, 32, torch.Generator().manual_seed(0))
    assert losses[-1] < 0.5 * losses[0]


@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory):
    from l2b_nav.eval.train_verb import final_table

    out = tmp_path_factory.mktemp("run")
    final_table(train(TrainConfig(**SMOKE), out, progress=False), TrainConfig(**SMOKE), 1)  # as the train verb
    return out


def test_rl_smoke_run_writes_a_loadable_model(smoke_run):
    for name in ("model.pt", "model.json", "log.csv", "checkpoint.pt", "config.json"):
        assert (smoke_run / name).is_file(), name
    meta = json.loads((smoke_run / "model.json").read_text())
    assert meta["policy"] == "l2b_sarl" and meta["action_set"] == 17
    assert meta["rl_episodes"] >= 12 and meta["wall_time_s"] > 0 and meta["commit"]
    assert set(meta["evaluation"]["5"]) >= {"success", "collision", "timeout", "time", "beep_frequency"}
    # train's final table is the deployed robot's: the policy node's guards on
    assert meta["final_eval_guards"] == {"stall_window": 2.0, "goal_tiebreak": 0.01} and meta["final_eval_s"] >= 0
    assert meta["cpu"]["capability"] and isinstance(meta["cpu"]["native_bf16"], bool)
    assert isinstance(meta["config"]["bf16_acting"], bool)  # "auto" is recorded as what ran
    planner = load_planner("l2b_sarl", model_path=smoke_run / "model.pt")
    assert len(planner.actions) == 17
    d = planner.decide(np.array([0, -4, 0, 0, 0.3, 0, 4, 1, 0, 1.0]), np.zeros((0, 5)), 0.0)
    assert np.hypot(d.vx, d.vy) <= 1.0 + 1e-9


def test_resume_continues_a_run(smoke_run, tmp_path):
    import shutil

    run = tmp_path / "run"
    shutil.copytree(smoke_run, run)
    cfg = dataclasses.replace(TrainConfig(**SMOKE), rl_episodes=18)
    (run / "config.json").write_text(json.dumps(dataclasses.asdict(cfg)))
    train(cfg, run, resume=True, progress=False)
    meta = json.loads((run / "model.json").read_text())
    assert meta["rl_episodes"] >= 18
    assert meta["imitation"]["episodes"] == 6  # imitation was not redone


def test_missing_and_corrupt_model_files(tmp_path):
    with pytest.raises(ModelError, match=r"does not exist.*python -m l2b_nav train"):
        load_planner("l2b_sarl", model_path=tmp_path / "nope.pt")
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a model")
    with pytest.raises(ModelError, match=r"bad.pt is corrupt.*python -m l2b_nav train"):
        load_planner("l2b_sarl", model_path=bad)


def test_model_that_does_not_match_the_code_is_refused(tmp_path):
    planner = Planner.untrained("sarl")
    path = planner.save(tmp_path / "sarl.pt")
    with pytest.raises(ModelError, match="policy 'sarl' != requested 'l2b_sarl'"):
        load_planner("l2b_sarl", model_path=path)
    blob = torch.load(path, weights_only=True)
    meta = json.loads(blob["meta_json"])
    meta["feature_layout"] = "something else"
    blob["meta_json"] = json.dumps(meta)
    torch.save(blob, path)
    with pytest.raises(ModelError, match="feature layout"):
        load_planner("sarl", model_path=path)


def test_evaluation_is_deterministic():
    planner = Planner.untrained("l2b_sarl", seed=3)
    a = evaluate_planner(planner, [5, 10], 3, first_case=7, workers=1)
    b = evaluate_planner(planner, [5, 10], 3, first_case=7, workers=2)
    assert json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)
    assert a["5"]["cases"] == 3


def test_bad_training_config_is_rejected():
    with pytest.raises(ValueError, match="policy='dqn'"):
        TrainConfig(policy="dqn")
    with pytest.raises(ValueError, match="num_envs=0"):
        TrainConfig(num_envs=0)
    with pytest.raises(ValueError, match="value_bound='yes'.*true or false"):
        TrainConfig(value_bound="yes")
    with pytest.raises(ValueError, match="beep_outcomes=1.*true or false"):
        TrainConfig(beep_outcomes=1)
    with pytest.raises(TypeError, match="ema_decay"):  # a removed key (docs/removed_knobs.json) is unknown
        TrainConfig(ema_decay=0.5)
    for bad in (1.5, -0.1, "late", True):
        with pytest.raises(ValueError, match=f"val_from={bad!r}.*fraction of rl_episodes"):
            TrainConfig(val_from=bad)


@pytest.mark.parametrize("native", [True, False])
def test_bf16_auto_is_bf16_only_where_the_cpu_has_it(monkeypatch, native):
    """bf16 emulated in software made training 2-3x slower on a CPU without AVX512-BF16 / AMX (docs/results.md
    §U): "auto", the default, resolves on construction to whether this CPU has it; true / false stay as given."""
    import l2b_nav.learn.train as train_mod
    from l2b_nav.eval.paper import recipe_of

    monkeypatch.setattr(train_mod, "native_bf16", lambda: native)
    cfg = TrainConfig.load(train_mod.DEFAULT_CONFIG)
    assert cfg.bf16_acting is native and cfg.bf16_learning is native
    given = TrainConfig(bf16_acting=True, bf16_learning=False)
    assert given.bf16_acting is True and given.bf16_learning is False
    for bad in ("fast", 1, None):
        with pytest.raises(ValueError, match=f"bf16_learning={bad!r}.*true, false or auto"):
            TrainConfig(bf16_learning=bad)
    # the precision is no part of the recipe: a sweep over hosts of both kinds is one grid
    a = dataclasses.asdict(TrainConfig(bf16_acting=True, bf16_learning=True))
    b = dataclasses.asdict(TrainConfig(bf16_acting=False, bf16_learning=False))
    assert recipe_of(a, "l2b_sarl") == recipe_of(b, "l2b_sarl") != recipe_of({**b, "batch_size": 100}, "l2b_sarl")


def test_a_run_that_keeps_bf16_on_a_cpu_without_it_warns(tmp_path, monkeypatch, capsys):
    """bf16 given (or kept by a run resumed from a host with it) where torch emulates it: train says so;
    the default there (auto: fp32) says nothing."""
    import l2b_nav.learn.train as train_mod

    monkeypatch.setattr(train_mod, "native_bf16", lambda: False)
    tiny = {**SMOKE, "rl_episodes": 4, "final_eval_cases": 0}
    train(TrainConfig(**tiny, bf16_learning=True, bf16_acting=False), tmp_path / "bf16", progress=False)
    err = capsys.readouterr().err
    assert "bf16_acting=False, bf16_learning=True" in err and "no bf16" in err and "fp32" in err
    train(TrainConfig(**tiny), tmp_path / "auto", progress=False)
    assert "bf16" not in capsys.readouterr().err


def test_eval_cli_writes_the_contract_json(tmp_path):
    from l2b_nav.__main__ import main

    out = tmp_path / "orca.json"
    assert main(["eval", "--policy", "orca", "--humans", "5", "10", "--cases", "2", "--first-case", "3",
                 "--workers", "1", "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    assert data["policy"] == "orca" and "beta" in data and "model" in data
    for n in ("5", "10"):
        row = data[n]
        assert set(row) >= {"success", "collision", "timeout", "time", "beep_frequency", "discomfort_frequency",
                            "min_separation", "cases"}
        assert row["cases"] == 2 and abs(row["success"] + row["collision"] + row["timeout"] - 1.0) < 1e-9


def test_eval_cli_rejects_bad_values(capsys):
    from l2b_nav.__main__ import main

    assert main(["eval", "--policy", "orca", "--cases", "0"]) == 2
    assert "--cases=0" in capsys.readouterr().err
    assert main(["eval", "--policy", "l2b_sarl", "--cases", "1", "--stall-window", "-1"]) == 2
    assert "--stall-window=-1" in capsys.readouterr().err


def test_eval_cli_val_stream_is_not_the_test_stream(tmp_path):
    from l2b_nav.__main__ import main
    from l2b_nav.eval.cli import _orca
    from l2b_nav.eval.runner import run_cases
    from l2b_nav.sim.config import EnvConfig

    outs = {}
    for stream in ("test", "val"):
        outs[stream] = tmp_path / f"{stream}.json"
        assert main(["eval", "--policy", "orca", "--humans", "10", "--cases", "4", "--workers", "1",
                     "--stream", stream, "--json", str(outs[stream])]) == 0
    test, val = (json.loads(outs[s].read_text()) for s in ("test", "val"))
    assert val["stream"] == "val" and test["stream"] == "test"
    assert test["10"] != val["10"]
    from l2b_nav import PACKAGE_DIR

    env = EnvConfig.from_yaml(PACKAGE_DIR.parent / "config" / "env.yaml").to_dict()
    ref = run_cases(_orca, (env,), [10], list(range(4)), "val", 1)[10]
    assert val["10"]["success"] == sum(e["outcome"] == "success" for e in ref) / 4


def test_skipping_early_validations_leaves_the_training_trajectory_unchanged(tmp_path):
    """val_from only decides which checkpoints are validated: the same seed trains the same weights (the
    logged losses and rates, and the last validation, are equal bit for bit), the skipped rows log no score
    and no checkpoint before val_from * rl_episodes is selected."""
    base = dict(SMOKE, final_eval_cases=0, rl_episodes=18, val_every=6, checkpoint_every=100)
    rows = {}
    for val_from in (0.0, 1.0):
        out = tmp_path / str(val_from)
        train(TrainConfig(**base, val_from=val_from), out, progress=False)
        rows[val_from] = (out / "log.csv").read_text().splitlines()
        meta = json.loads((out / "model.json").read_text())
        assert meta["best_episode"] >= val_from * 18
    full, late = ([r.split(",") for r in rows[v][1:]] for v in (0.0, 1.0))
    assert len(full) == len(late) >= 3
    score = rows[0.0][0].split(",").index("val_score")
    for a, b in zip(full, late):
        assert a[:score] == b[:score]
    assert all(r[score] for r in full) and [bool(r[score]) for r in late] == [False] * (len(late) - 1) + [True]
    assert full[-1][score] == late[-1][score]


def test_dataclass_defaults_match_the_training_yaml():
    from l2b_nav.learn.train import DEFAULT_CONFIG

    assert TrainConfig.load(DEFAULT_CONFIG) == TrainConfig()


def _spy_pushes(monkeypatch) -> list:
    """Record (reward, terminal, next self features) of every ReplayMemory.push during a run."""
    from l2b_nav.learn.replay import ReplayMemory

    pushes, original = [], ReplayMemory.push
    monkeypatch.setattr(ReplayMemory, "push", lambda self, s, r, s2, term: (
        pushes.append((r.copy(), term.copy(), s2[0].copy())), original(self, s, r, s2, term))[1])
    return pushes


@pytest.mark.parametrize("il_in_replay", [True, False])
def test_demonstrations_seed_the_replay_memory_only_when_asked(tmp_path, monkeypatch, il_in_replay):
    pushes = _spy_pushes(monkeypatch)
    cfg = TrainConfig(**{**SMOKE, "il_in_replay": il_in_replay, "rl_episodes": 4, "final_eval_cases": 0})
    train(cfg, tmp_path, progress=False)
    states = json.loads((tmp_path / "model.json").read_text())["imitation"]["states"]
    first_r, first_term, *_ = pushes[0]
    # demonstrations enter as terminal transitions whose reward is the discounted return
    assert (len(first_r) == states and first_term.all()) == il_in_replay
    assert len(first_r) == cfg.num_envs or il_in_replay


def test_a_push_larger_than_the_memory_keeps_the_newest_rows():
    from l2b_nav.learn.replay import ReplayMemory

    memory = ReplayMemory(3, 2)
    s = (np.arange(5.0)[:, None].repeat(6, 1), np.zeros((5, 2, 7)), np.ones((5, 2), bool))
    memory.push(s, np.arange(5.0), s, np.zeros(5, bool))
    assert len(memory) == 3 and sorted(memory.reward.tolist()) == [2.0, 3.0, 4.0]
    assert sorted(memory.s_self[:, 0].tolist()) == [2.0, 3.0, 4.0]


def test_eval_env_set_moves_the_planner_actions_and_discount_with_the_world():
    from l2b_nav.eval.cli import _load_trained

    base = _load_trained("l2b_sarl", 0.2, None)
    slow = _load_trained("l2b_sarl", 0.2, None, env_set={"v_pref": 0.5})
    speeds = np.hypot(slow.actions[:, 0], slow.actions[:, 1])
    assert abs(speeds.max() - 0.5) < 1e-9 and abs(np.hypot(base.actions[:, 0], base.actions[:, 1]).max() - 1.0) < 1e-9
    assert abs(slow.discount - 0.9 ** 0.125) < 1e-12 and abs(base.discount - 0.9 ** 0.25) < 1e-12
    faster = _load_trained("l2b_sarl", 0.2, None, env_set={"time_step": 0.5})
    assert abs(faster.discount - 0.9 ** 0.5) < 1e-12 and len(faster.actions) == len(base.actions) == 17


def test_eval_env_set_rejects_changing_the_action_set(capsys):
    from l2b_nav.__main__ import main

    assert main(["eval", "--policy", "l2b_sarl", "--cases", "1", "--env-set", "beep=false"]) == 2
    err = capsys.readouterr().err
    assert "--env-set beep=False is invalid" in err and "action set is fixed" in err


def test_eval_env_set_reaches_the_orca_baseline(tmp_path):
    from l2b_nav.__main__ import main

    out = tmp_path / "orca.json"
    assert main(["eval", "--policy", "orca", "--humans", "5", "--cases", "2", "--workers", "1",
                 "--env-set", "time_limit=1.0", "--json", str(out)]) == 0
    assert json.loads(out.read_text())["5"]["timeout"] == 1.0  # 8 m cannot be covered in 1 s


def test_env_mix_worlds_and_response_tracking_reach_training_and_the_model(tmp_path):
    cfg = TrainConfig(**{**SMOKE, "env_mix": [{"compliance": 0.0}, {"reaction": "steer", "compliance": 0.5}]})
    assert cfg.world_variant(4) == {"compliance": 0.0} and cfg.world_variant(7)["reaction"] == "steer"
    path = train(cfg, tmp_path, progress=False)
    meta = json.loads(path.with_suffix(".json").read_text())
    assert meta["response_tracking"] is True and meta["compliance_prior"] == 0.5
    assert meta["config"]["env_mix"] == cfg.env_mix
    assert meta["env"]["compliance"] == 1.0  # the model's own world stays the paper's
    planner = load_planner("l2b_sarl", model_path=path)
    assert planner.response_tracking and planner.compliance_prior == 0.5


@pytest.mark.parametrize(("change", "word"), [({"env_mix": [{"compliance": 2.0}]}, "compliance=2.0"),
                                              ({"env_mix": [{"loudness": 1}]}, "loudness"),
                                              ({"env_mix": {"compliance": 0.5}}, "env_mix="),
                                              ({"compliance_prior": 1.5}, "compliance_prior=1.5"),
                                              ({"response_pooling": -1.0}, "response_pooling=-1.0"),
                                              ({"response_tracking": "yes"}, "response_tracking='yes'")])
def test_bad_robustness_settings_are_rejected(change, word):
    with pytest.raises(ValueError, match=word):
        TrainConfig(**{**SMOKE, **change})


def test_vec_worlds_apply_the_variant_of_each_case():
    from l2b_nav.learn.vec import VecWorlds
    from l2b_nav.sim.config import EnvConfig

    vec = VecWorlds(EnvConfig(), 3, "val", [0, 1, 2], lambda: 5, 5, lambda k: {"compliance": k / 2})
    assert [w.cfg.compliance for w in vec.worlds] == [0.0, 0.5, 1.0]
    assert not vec.worlds[0].crowd.responsive.any() and vec.worlds[2].crowd.responsive.all()


def test_adam_multi_tensor_update_equals_the_per_tensor_loop_bit_for_bit():
    """``train.adam`` (foreach) must leave every bundled model reproducible by ``train``."""
    import copy

    from l2b_nav.learn.network import ValueNetwork
    from l2b_nav.learn.train import adam

    torch.manual_seed(5)
    a = ValueNetwork(human_dim=9)
    b = copy.deepcopy(a)
    opt_a, opt_b = adam(a, 1e-3), torch.optim.Adam(b.parameters(), lr=1e-3, foreach=False)
    for _ in range(20):
        mask = torch.rand(16, 6) > 0.3
        batch, y = (torch.randn(16, 6), torch.randn(16, 6, 9), mask), torch.randn(16)
        for net, opt in ((a, opt_a), (b, opt_b)):
            opt.zero_grad()
            torch.nn.functional.mse_loss(net(*batch), y).backward()
            opt.step()
    assert all(torch.equal(p, q) for p, q in zip(a.parameters(), b.parameters()))


def test_resume_keeps_the_multi_tensor_adam_update(smoke_run, tmp_path, monkeypatch):
    """A checkpoint written before ``train.adam`` existed holds foreach=None in its optimizer state;
    resuming from it must still run the multi-tensor update (same values, fewer operations)."""
    import shutil

    import l2b_nav.learn.train as train_mod

    out = tmp_path / "run"
    shutil.copytree(smoke_run, out)
    blob = torch.load(out / "checkpoint.pt", weights_only=False)
    for g in blob["optimizer"]["param_groups"]:
        g["foreach"] = None
    torch.save(blob, out / "checkpoint.pt")
    made, real = [], train_mod.adam
    monkeypatch.setattr(train_mod, "adam", lambda *a: made.append(real(*a)) or made[-1])
    train(dataclasses.replace(TrainConfig(**SMOKE), rl_episodes=18), out, resume=True, progress=False)
    assert made and all(g["foreach"] is True for g in made[0].param_groups)


