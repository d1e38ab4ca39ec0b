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

# the paper's world alone, beep-trusting lookahead (the recipes before the robust one; scripts/_lib.sh)
PAPER_WORLD = dict(env_mix=[], response_tracking=False, response_feature=False)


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
    out = tmp_path_factory.mktemp("run")
    train(TrainConfig(**SMOKE), out, progress=False)
    return out


def test_rl_smoke_run_writes_a_loadable_model(smoke_run):
    for name in ("model.pt", "model.json", "log.csv", "checkpoint.pt", "config.json"):
        assert (smoke_run / name).is_file(), name
    meta = json.loads((smoke_run / "model.json").read_text())
    assert meta["policy"] == "l2b_sarl" and meta["action_set"] == 17
    assert meta["rl_episodes"] >= 12 and meta["wall_time_s"] > 0 and meta["commit"]
    assert set(meta["evaluation"]["5"]) >= {"success", "collision", "timeout", "time", "beep_frequency"}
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
    with pytest.raises(ValueError, match="timeouts='ignore'.*bootstrap"):
        TrainConfig(timeouts="ignore")
    with pytest.raises(ValueError, match="value_bound='yes'.*true or false"):
        TrainConfig(value_bound="yes")
    with pytest.raises(ValueError, match="td_value_bound=1.*true or false"):
        TrainConfig(td_value_bound=1)
    with pytest.raises(ValueError, match="pack_humans='fast'.*true or false"):
        TrainConfig(pack_humans="fast")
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


@pytest.mark.parametrize("key", ["value_bound", "pack_humans", "response_pooling", "val_from"])
def test_resuming_a_run_from_before_a_key_keeps_its_old_value(tmp_path, monkeypatch, key):
    """An old run's config.json has no value_bound (no pack_humans, ...): its resumed part must not switch the
    bound on (nor pack its updates, pool responses or skip the validations its first part ran)."""
    import l2b_nav.learn.train as train_mod
    from l2b_nav.__main__ import main

    cfg = dataclasses.asdict(TrainConfig())
    del cfg[key]
    (tmp_path / "config.json").write_text(json.dumps(cfg))
    seen = {}
    monkeypatch.setattr(train_mod, "train", lambda c, out, resume=False, **kw: seen.setdefault("cfg", c))
    main(["train", "--out", str(tmp_path), "--resume"])
    assert getattr(seen["cfg"], key) == {"value_bound": False, "pack_humans": False, "response_pooling": 0.0,
                                         "val_from": 0.0}[key] != getattr(TrainConfig(), key)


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
    assert main(["eval", "--policy", "orca", "--cases", "1", "--value-bound", "on"]) == 2
    assert "--value-bound: a setting of a learned value (sarl, l2b_sarl); the orca baseline has none" in \
        capsys.readouterr().err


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


def test_staged_episodes_keep_their_rows_after_the_arrays_change():
    from l2b_nav.learn.replay import EpisodeStaging

    staging = EpisodeStaging(2)
    s = (np.zeros((2, 6)), np.zeros((2, 3, 7)), np.ones((2, 3), bool))
    for step in range(3):
        s[0][:] = step  # the training loop overwrites its arrays in place between steps
        staging.add(s, np.array([step, -step], float), s, np.array([False, step == 2]))
    (self_f, _h, _m), r, _s2, term, ceiling = staging.pop(1)
    assert self_f[:, 0].tolist() == [0, 1, 2] and r.tolist() == [0, -1, -2] and term.tolist() == [False, False, True]
    assert np.isinf(ceiling).all()  # no ceiling given: the TD targets are not clipped
    assert staging.rows[1] == [] and len(staging.rows[0]) == 3
    staging.add(s, np.zeros(2), s, np.zeros(2, bool), np.array([0.5, 0.25]))  # timeouts=drop keeps ceilings
    assert staging.pop(1)[4].tolist() == [0.25]


def _spy_pushes(monkeypatch) -> list:
    """Record (reward, terminal, next self features, ceiling) of every ReplayMemory.push during a run."""
    from l2b_nav.learn.replay import ReplayMemory

    pushes, original = [], ReplayMemory.push
    monkeypatch.setattr(ReplayMemory, "push", lambda self, s, r, s2, term, ceiling=None: (
        pushes.append((r.copy(), term.copy(), s2[0].copy(), None if ceiling is None else ceiling.copy())),
        original(self, s, r, s2, term, ceiling))[1])
    return pushes


@pytest.mark.parametrize("timeouts", ["bootstrap", "terminal", "drop"])
def test_time_limit_transitions_follow_the_timeouts_rule(tmp_path, monkeypatch, timeouts):
    # a 0.5 s time limit: every episode times out after two steps
    pushes = _spy_pushes(monkeypatch)
    cfg = TrainConfig(**{**SMOKE, "env": {"time_limit": 0.5}, "timeouts": timeouts,
                         "il_episodes": 0, "final_eval_cases": 0, "batch_size": 4})
    train(cfg, tmp_path, progress=False)
    meta = json.loads((tmp_path / "model.json").read_text())
    terminal = np.concatenate([term for _r, term, *_ in pushes]) if pushes else np.zeros(0, bool)
    if timeouts == "drop":  # nothing ever enters the memory, so nothing is learned
        assert not pushes and meta["grad_steps"] == 0
    else:  # every second step ends an episode at the time limit: y = r only under "terminal"
        assert meta["grad_steps"] > 0 and terminal.mean() == pytest.approx(0.5 if timeouts == "terminal" else 0.0)


def test_dropping_timeouts_keeps_whole_finished_episodes(tmp_path, monkeypatch):
    pushes = _spy_pushes(monkeypatch)
    # a crowd of 20: the barely imitated robot collides in some of the 12 episodes
    train(TrainConfig(**{**SMOKE, **PAPER_WORLD, "timeouts": "drop", "il_in_replay": False, "final_eval_cases": 0,
                         "curriculum": [[0.0, [20]]]}), tmp_path, progress=False)
    assert pushes  # success and collision episodes do enter the memory, each as one batch ending terminal
    assert all(term[-1] and not term[:-1].any() for _r, term, *_ in pushes)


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
    memory.push(s, np.arange(5.0), s, np.zeros(5, bool), np.arange(5.0) / 10)
    assert len(memory) == 3 and sorted(memory.reward.tolist()) == [2.0, 3.0, 4.0]
    assert (memory.ceiling * 10).round().tolist() == memory.reward.tolist()  # rows stay aligned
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
    assert "--env-set beep=False is invalid" in err and "--beep-override never" in err


def test_replay_memory_keeps_a_ceiling_per_transition():
    from l2b_nav.learn.replay import ReplayMemory

    memory = ReplayMemory(4, 2)
    s = (np.zeros((2, 6)), np.zeros((2, 2, 7)), np.ones((2, 2), bool))
    memory.push(s, np.zeros(2), s, np.zeros(2, bool))  # no ceiling: +inf, the TD target is not clipped
    memory.push(s, np.ones(2), s, np.zeros(2, bool), np.array([0.5, 0.25]))
    assert memory.ceiling.tolist() == [float("inf"), float("inf"), 0.5, 0.25]
    _s, reward, _s2, _term, ceiling = memory.sample(64, torch.Generator().manual_seed(0))
    assert ((reward == 0) == torch.isinf(ceiling)).all() and set(ceiling.tolist()) == {0.25, 0.5, float("inf")}


def test_td_value_bound_ceilings_are_the_bound_of_each_next_state(tmp_path, monkeypatch):
    from l2b_nav.learn.planner import value_ceiling
    from l2b_nav.sim.config import EnvConfig

    pushes = _spy_pushes(monkeypatch)
    cfg = TrainConfig(**{**SMOKE, "td_value_bound": True, "final_eval_cases": 0})
    train(cfg, tmp_path, progress=False)
    env_cfg = cfg.env_config()
    assert env_cfg == EnvConfig.from_dict(json.loads((tmp_path / "model.json").read_text())["env"])
    discount = cfg.gamma ** (env_cfg.time_step * env_cfg.v_pref)
    grid = np.arange(1, int(env_cfg.time_limit / env_cfg.time_step) + 1) * env_cfg.time_step  # every t'
    seen = [push[2:] for push in pushes]  # (next self features, ceiling)
    rl = seen[1:]  # the first push is the imitation memory: terminal, never clipped
    assert seen[0][1] is None and rl
    for self_next, ceiling in rl:
        # each ceiling is the bound of its own s' (d_g, r_c from the rotated state) at a step time t'
        table = value_ceiling(self_next[:, :1], self_next[:, 2:3], grid[None, :], env_cfg, discount)
        assert (np.abs(table - ceiling[:, None]) < 1e-6).any(axis=1).all()


def test_td_value_bound_changes_the_weights_only_through_the_ceiling(tmp_path, monkeypatch):
    import l2b_nav.learn.train as train_mod

    def last_weights(out):
        return torch.load(out / "checkpoint.pt", weights_only=False)["net"]

    base = dict(SMOKE, **PAPER_WORLD, final_eval_cases=0)
    train(TrainConfig(**base), tmp_path / "off", progress=False)
    # whether the real ceiling binds in a run this short depends on its trajectory: a ceiling of 0
    # binds wherever V_target(s') > 0, so it must reach the weights
    monkeypatch.setattr(train_mod, "value_ceiling", lambda d_goal, *a: np.zeros(len(d_goal)))
    train(TrainConfig(**base, td_value_bound=True), tmp_path / "on", progress=False)
    monkeypatch.setattr(train_mod, "value_ceiling", lambda d_goal, *a: np.full(len(d_goal), np.inf))
    train(TrainConfig(**base, td_value_bound=True), tmp_path / "inf", progress=False)
    off, on, inf = (last_weights(tmp_path / k) for k in ("off", "on", "inf"))
    assert all(torch.equal(off[k], inf[k]) for k in off)  # an infinite ceiling is the default run, bit for bit
    assert any(not torch.equal(off[k], on[k]) for k in off)  # a binding ceiling clips targets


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
    assert meta["response_tracking"] is True and meta["compliance_prior"] == 1.0
    assert meta["config"]["env_mix"] == cfg.env_mix
    assert meta["env"]["compliance"] == 1.0  # the model's own world stays the paper's
    planner = load_planner("l2b_sarl", model_path=path)
    assert planner.response_tracking and planner.compliance_prior == 1.0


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


def test_pack_humans_runs_every_update_on_the_packed_forward(tmp_path, monkeypatch):
    """pack_humans=true sends every imitation and TD update through ValueNetwork.forward_packed (equal to
    forward up to rounding, test_learn_network), and only then; acting and validation keep forward."""
    from l2b_nav.learn.network import ValueNetwork

    calls = []
    packed = ValueNetwork.forward_packed
    monkeypatch.setattr(ValueNetwork, "forward_packed", lambda self, *a: calls.append(len(a[0])) or packed(self, *a))
    base = dict(SMOKE, final_eval_cases=0, rl_episodes=6)
    train(TrainConfig(**base, pack_humans=False), tmp_path / "padded", progress=False)
    assert calls == []
    train(TrainConfig(**base, pack_humans=True), tmp_path / "packed", progress=False)
    meta = json.loads((tmp_path / "packed" / "model.json").read_text())
    updates = meta["grad_steps"] * 2  # a target pass and a forward per TD update
    assert calls.count(SMOKE["batch_size"]) >= updates > 0
    il_batches = len(calls) - 2 * meta["grad_steps"]
    assert il_batches >= SMOKE["il_epochs"]  # the imitation fit went through it as well
    # only update batches: TD batches and imitation batches (il_batch and the remainder), never the
    # B x 17 next states of acting or validation
    il_batch = TrainConfig(**base).il_batch
    assert set(calls) <= {SMOKE["batch_size"], il_batch, meta["imitation"]["states"] % il_batch}
    assert meta["config"]["pack_humans"] is True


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


def test_a_config_from_before_a_later_key_reads_as_that_keys_old_value():
    """Models trained before ``pack_humans`` and ``response_pooling`` existed did the padded updates without
    pooling: the report reads their configs so (``train.BEFORE_KEYS``). The fast recipe's beta = 0.2 model is the
    default recipe (its config predates ``val_from``, which is no part of a recipe: ``paper.NOT_RECIPE``). The
    pooled model bundled before it is the default recipe with the TD update before the fast recipe; the one
    before that (no pooling, a config without either key) has no pooling either: three recipes."""
    from l2b_nav.bench.train import PADDED
    from l2b_nav.eval.paper import recipe_of
    from l2b_nav.learn.planner import MODELS_DIR, bundled_model_path
    from l2b_nav.learn.train import DEFAULT_CONFIG

    new = dataclasses.asdict(TrainConfig.load(DEFAULT_CONFIG, seed=7))
    fast = json.loads((MODELS_DIR / "l2b_sarl_beta0.2_fast.json").read_text())["config"]  # bundled until §Y
    assert "val_from" not in fast and new["val_from"] == 0.75
    assert recipe_of(fast, "l2b_sarl") == recipe_of(new, "l2b_sarl")
    bundled = json.loads(bundled_model_path("l2b_sarl", 0.2).with_suffix(".json").read_text())["config"]
    assert recipe_of(bundled, "l2b_sarl") == recipe_of({**new, "beep_outcomes": True, "compliance_prior": 0.5},
                                                       "l2b_sarl")  # the bundled recipe since results.md §Y
    pooled = json.loads((MODELS_DIR / "l2b_sarl_beta0.2_pooled.json").read_text())["config"]
    assert recipe_of(pooled, "l2b_sarl") == recipe_of({**new, **PADDED}, "l2b_sarl")
    before = json.loads((MODELS_DIR / "l2b_sarl_beta0.2_unpooled.json").read_text())["config"]
    assert "pack_humans" not in before and "response_pooling" not in before
    assert recipe_of(before, "l2b_sarl") == recipe_of({**new, **PADDED, "response_pooling": 0.0}, "l2b_sarl")
    assert len({json.dumps(recipe_of(c, "l2b_sarl"), sort_keys=True) for c in (new, pooled, before)}) == 3
