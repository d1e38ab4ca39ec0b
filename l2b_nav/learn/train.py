"""``python -m l2b_nav train``: imitation learning from ORCA, then V-learning (paper Sec. V-A).

Read top to bottom: config -> imitation data -> imitation fit -> RL loop (act in a batch of
worlds with the lookahead planner, store transitions, TD updates against a target network,
validate, checkpoint) -> select the best validated weights -> model files. The ``train`` verb
(``eval.train_verb``) then adds the final test table; nothing here imports ``eval`` or a CLI.
"""
from __future__ import annotations

import copy
import csv
import dataclasses
import functools
import json
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
import yaml

from .. import PACKAGE_DIR
from ..provenance import git_commit
from ..sim.config import EnvConfig
from ..sim.metrics import format_table, selection_score, summarize
from ..sim.scenario import case_rng, circle_crossing
from ..sim.world import World
from .features import HUMAN_DIM, RESPONSE_FIELDS, rotate, to_tensors
from .network import ValueNetwork
from .orca_policy import OrcaPolicy
from .planner import POLICIES, Planner, pad_humans, self_dim
from .profile import profile_of
from .replay import ReplayMemory
from .response import check_pooling
from .tracker import track
from .vec import VecWorlds, run_batched

DEFAULT_CONFIG = PACKAGE_DIR.parent / "config" / "train.yaml"


def native_bf16() -> bool:
    """Whether this x86 CPU has bf16 arithmetic in hardware (AVX512-BF16 or AMX). Elsewhere torch emulates it and
    the training loop ran 2.2x slower in bf16 than in fp32 (docs/lab_log.md), so ``bf16_*: auto`` means fp32
    there. Other CPUs (ARM with bf16 included) read as False: fp32, the safe choice."""
    try:
        return bool(torch.cpu._is_avx512_bf16_supported() or torch.cpu._is_amx_tile_supported())
    except AttributeError:  # a torch without these probes: assume the safe fp32
        return False


def cpu_info() -> dict:
    """What a model's timings depend on: torch's CPU kernel level and whether bf16 runs in hardware."""
    return {"capability": torch.backends.cpu.get_cpu_capability(), "native_bf16": native_bf16()}


@dataclass
class TrainConfig:
    """Every training hyper-parameter; sources are given in ``config/train.yaml``."""

    policy: str = "l2b_sarl"
    beta: float = 0.2
    seed: int = 0
    env: dict = field(default_factory=dict)  # overrides of config/env.yaml
    gamma: float = 0.9
    # imitation learning
    il_episodes: int = 1000
    il_densities: list = field(default_factory=lambda: [5, 10, 15, 20])
    il_epochs: int = 10
    il_lr: float = 0.001
    il_batch: int = 100
    il_safety_space: float = 0.15
    il_in_replay: bool = True
    # reinforcement learning
    rl_episodes: int = 4000
    rl_lr: float = 0.001
    batch_size: int = 200
    num_envs: int = 32
    grad_steps_per_step: int = 2
    target_update_steps: int = 250
    replay_capacity: int = 100000
    eps_start: float = 0.5
    eps_end: float = 0.05
    eps_fraction: float = 0.25
    curriculum: list = field(default_factory=lambda: [[0.0, [10]], [0.5, [5, 10, 15, 20]]])
    bf16_acting: bool | str = "auto"  # bf16 autocast of the acting pass; "auto": where the CPU has bf16 (native_bf16)
    bf16_learning: bool | str = "auto"  # the same for the TD updates; both become true / false on construction
    lr_final_fraction: float = 0.1
    closest_only: bool = False  # the value net sees only the closest pedestrian (Eq. 11 crowd-agent state)
    value_bound: bool = True
    # worlds in which a beep may fail: each episode's world is env_mix[case % len] (overrides of env)
    env_mix: list = field(default_factory=lambda: [{}, {"compliance": 0.5}, {"compliance": 0.0},
                                                   {"reaction": "steer"}])
    # per-pedestrian response estimate in the lookahead, also a value-network input (learn.response, learn.features)
    response_tracking: bool = True
    compliance_prior: float = 0.5  # assumed response of a pedestrian not yet beeped (response_tracking)
    response_pooling: float = 0.1  # > 0: unobserved pedestrians get the crowd's observed response (learn.response)
    beep_outcomes: bool = True  # lookahead: V(s') of a beep reaching unverified pedestrians = its expectation over
    # "they react" and "they do not", each with the response features it would show (learn.planner)
    # validation / checkpoints
    val_every: int = 500
    val_from: float = 0.75  # validate (and select) from this fraction of rl_episodes on; earlier rows log no score
    val_cases: int = 100
    val_densities: list = field(default_factory=lambda: [5, 10, 15, 20])
    checkpoint_every: int = 1000
    final_eval_cases: int = 500
    final_eval_densities: list = field(default_factory=lambda: [5, 10, 15, 20])

    def __post_init__(self):
        if self.policy not in POLICIES:
            raise ValueError(f"policy={self.policy!r} is invalid: expected one of {list(POLICIES)}")
        for name in ("il_episodes", "rl_episodes", "il_epochs", "final_eval_cases"):
            if int(getattr(self, name)) < 0:
                raise ValueError(f"{name}={getattr(self, name)} is invalid: expected an integer >= 0")
        for name in ("num_envs", "batch_size", "il_batch", "val_every", "val_cases", "checkpoint_every",
                     "replay_capacity", "target_update_steps"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"{name}={getattr(self, name)} is invalid: expected an integer >= 1")
        for name in ("bf16_acting", "bf16_learning"):  # resolved now, so config.json records what ran
            if getattr(self, name) == "auto":
                setattr(self, name, native_bf16())
        for name in ("il_in_replay", "bf16_acting", "bf16_learning", "closest_only", "value_bound",
                     "response_tracking", "beep_outcomes"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name}={getattr(self, name)!r} is invalid: expected true"
                                 + (", false or auto" if name.startswith("bf16") else " or false"))
        if isinstance(self.val_from, bool) or not (isinstance(self.val_from, (int, float))
                                                   and 0.0 <= self.val_from <= 1.0):
            raise ValueError(f"val_from={self.val_from!r} is invalid: expected a fraction of rl_episodes in [0, 1] "
                             "(0 = validate from the first val_every episodes on)")
        if not 0.0 <= self.beta <= 10.0:
            raise ValueError(f"beta={self.beta} is invalid: expected a number in [0, 10] (paper: 0.1..0.4)")
        if not 0.0 < self.gamma < 1.0:
            raise ValueError(f"gamma={self.gamma} is invalid: expected a number in (0, 1)")
        if not (isinstance(self.compliance_prior, (int, float)) and 0.0 <= self.compliance_prior <= 1.0):
            raise ValueError(f"compliance_prior={self.compliance_prior!r} is invalid: expected a number in [0, 1]")
        check_pooling(self.response_pooling)
        if not isinstance(self.env_mix, list) or not all(isinstance(w, dict) for w in self.env_mix):
            raise ValueError(f"env_mix={self.env_mix!r} is invalid: expected a list of env overrides, "
                             "e.g. [{compliance: 0.5}, {reaction: steer}]")
        base = EnvConfig().to_dict()
        for world in self.env_mix:  # names and values are checked now, not mid-run
            EnvConfig.from_dict({**base, **self.env, **world})

    def world_variant(self, case: int) -> dict:
        """Environment overrides of the world of ``case`` (``env_mix``; {} without a mix)."""
        return dict(self.env_mix[case % len(self.env_mix)]) if self.env_mix else {}

    @classmethod
    def load(cls, path: Path | None, **overrides) -> TrainConfig:
        data = yaml.safe_load(Path(path).read_text()) if path else {}
        known = {f.name for f in dataclasses.fields(cls)}
        bad = sorted(set(data or {}) - known)
        if bad:
            raise ValueError(f"unknown training parameter(s) {bad} in {path}")
        data = {**(data or {}), **{k: v for k, v in overrides.items() if v is not None}}
        return cls(**data)

    def env_config(self) -> EnvConfig:
        base = EnvConfig.from_yaml(PACKAGE_DIR.parent / "config" / "env.yaml") \
            if (PACKAGE_DIR.parent / "config" / "env.yaml").is_file() else EnvConfig()
        return base.replace(**{**self.env, "beta": float(self.beta), "beep": self.policy == "l2b_sarl"})


def apply_sets(cfg: TrainConfig, sets: dict) -> TrainConfig:
    """``--set KEY=VALUE`` overrides (``env.KEY`` for the environment) applied to a config."""
    for key, value in sets.items():
        if key.startswith("env."):
            cfg = dataclasses.replace(cfg, env={**cfg.env, key[4:]: value})
        elif key in {f.name for f in dataclasses.fields(TrainConfig)}:
            cfg = dataclasses.replace(cfg, **{key: value})
        else:
            raise ValueError(f"--set {key}: unknown training parameter")
    return cfg


def new_run_config(config: Path | None, sets: dict, **overrides) -> TrainConfig:
    """The config a new ``train --config CONFIG --policy/--beta/--seed ... --set SETS`` run trains with."""
    config = DEFAULT_CONFIG if config is None else Path(config)
    if not config.is_file():
        raise ValueError(f"--config {config} does not exist")
    return apply_sets(TrainConfig.load(config, **overrides), sets)


# ---------------------------------------------------------------------------------------------
def discounted_values(rewards: list[float], discount: float) -> list[float]:
    """V(s_i) = sum_{t>=i} discount^(t-i) r_t (CrowdNav's imitation targets)."""
    out, acc = [], 0.0
    for r in reversed(rewards):
        acc = r + discount * acc
        out.append(acc)
    return out[::-1]


def collect_demonstrations(cfg: TrainConfig, env_cfg: EnvConfig, discount: float):
    """ORCA robot episodes from the train stream; successful and collision episodes are kept."""
    orca = OrcaPolicy(env_cfg, safety_space=cfg.il_safety_space)
    rng = np.random.default_rng(cfg.seed)
    robots, humans_list, values, outcomes = [], [], [], []
    for k in range(cfg.il_episodes):
        n = int(rng.choice(cfg.il_densities))
        wcfg = env_cfg.replace(num_humans=n)
        world = World(wcfg, circle_crossing(wcfg, case_rng("train", 10_000_000 + k)))
        states, rewards = [], []
        while not world.done:
            states.append((world.robot_state(), world.human_states()))
            d = orca.decide(world.robot_state(), world.human_states(), world.time)
            # a unicycle follows ORCA's velocity through the tracker of learn.tracker
            u = track(wcfg, d.vx, d.vy, world.robot_theta) if wcfg.unicycle else (d.vx, d.vy)
            rewards.append(world.step(*u, False).reward)
        outcomes.append(world.metrics.outcome)
        if world.metrics.outcome in ("success", "collision"):
            for (r, h), v in zip(states, discounted_values(rewards, discount)):
                robots.append(r)
                humans_list.append(h)
                values.append(v)
    return robots, humans_list, np.array(values), outcomes


def demonstration_states(robots, humans_list, n_max: int, prior: float | None = None, heading: bool = False):
    """Rotated joint states (self, human, mask) of demonstration steps, padded to ``n_max`` humans;
    ``prior``: with response features, every pedestrian at (prior, not observed) (ORCA never beeps);
    ``heading``: with the heading features (unicycle)."""
    humans, mask = pad_humans(humans_list, n_max)
    response = None if prior is None else (np.full(mask.shape, prior), np.zeros(mask.shape, dtype=bool))
    return (*rotate(np.stack(robots), humans, response, heading), mask)


def adam(net: ValueNetwork, lr: float, state: dict | None = None) -> torch.optim.Adam:
    """Adam with the multi-tensor update: the same values bit for bit as the per-tensor loop (tested),
    in fewer operations. ``state``: an optimizer state to resume from; it keeps the multi-tensor update
    even if saved before it (a loaded state brings back its own settings)."""
    opt = torch.optim.Adam(net.parameters(), lr=lr, foreach=True)
    if state is not None:
        opt.load_state_dict(state)
        for group in opt.param_groups:
            group["foreach"] = True
    return opt


def fit_values(net: ValueNetwork, states, values, epochs: int, lr: float, batch: int,
               gen: torch.Generator) -> list[float]:
    """Imitation: regress V on demonstration returns (MSE, Adam); ``states`` from
    :func:`demonstration_states`. Returns the loss per epoch."""
    s, h, m = to_tensors(*states)
    y = torch.tensor(values, dtype=torch.float32)
    opt = adam(net, lr)
    losses = []
    net.train()
    for _ in range(epochs):
        perm = torch.randperm(len(y), generator=gen)
        total = 0.0
        for i in range(0, len(y), batch):
            j = perm[i:i + batch]
            loss = torch.nn.functional.mse_loss(net.forward_packed(s[j], h[j], m[j]), y[j])
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += float(loss.detach()) * len(j)
        losses.append(total / max(len(y), 1))
    net.eval()
    return losses


def epsilon_at(cfg: TrainConfig, episode: int) -> float:
    """Linear decay from eps_start to eps_end over the first eps_fraction of the episodes."""
    horizon = max(1.0, cfg.eps_fraction * cfg.rl_episodes)
    frac = min(1.0, episode / horizon)
    return cfg.eps_start + frac * (cfg.eps_end - cfg.eps_start)


def densities_at(cfg: TrainConfig, episode: int) -> list[int]:
    """Density curriculum: the last stage whose start fraction has been reached."""
    frac = episode / max(1, cfg.rl_episodes)
    choice = cfg.curriculum[0][1]
    for start, dens in cfg.curriculum:
        if frac >= start:
            choice = dens
    return list(choice)


def validate(planner: Planner, cfg: TrainConfig, env_cfg: EnvConfig) -> dict:
    """Greedy validation on the val stream, each case in its ``env_mix`` world."""
    eps = run_batched(planner, env_cfg, cfg.val_densities, list(range(cfg.val_cases)), stream="val",
                      variant=cfg.world_variant if cfg.env_mix else None)
    table = {str(n): summarize(e) for n, e in eps.items()}
    table["score"] = selection_score(table)
    return table


class Progress:
    def __init__(self, total: int, enabled: bool):
        self.total, self.enabled, self.t0, self.last = total, enabled, time.time(), 0.0

    def update(self, done: int, text: str) -> None:
        now = time.time()
        if not self.enabled or (now - self.last < 1.0 and done < self.total):
            return
        self.last = now
        frac = done / max(1, self.total)
        bar = "#" * int(30 * frac)
        sys.stderr.write(f"\r[{bar:<30}] {done}/{self.total} {text} {time.time() - self.t0:5.0f}s ")
        sys.stderr.flush()

    def close(self) -> None:
        if self.enabled:
            sys.stderr.write("\n")


# ---------------------------------------------------------------------------------------------
def train(cfg: TrainConfig, out: Path, resume: bool = False, progress: bool = True) -> Path:
    """Run imitation + V-learning into ``out``; returns the path of model.pt (its metadata without a test
    table: the ``train`` verb adds it)."""
    t_start = time.time()
    commit = git_commit()  # the code this run starts from
    if (cfg.bf16_acting or cfg.bf16_learning) and not native_bf16():  # e.g. a run resumed on another host
        print(f"warning: bf16_acting={cfg.bf16_acting}, bf16_learning={cfg.bf16_learning}, but this CPU has no bf16 "
              "in hardware: torch emulates it and training runs about 2x slower than in fp32 (a new run's "
              "default, auto, picks fp32 here)", file=sys.stderr, flush=True)
    out.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(1)
    torch.manual_seed(cfg.seed)
    gen = torch.Generator().manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed + 1)
    env_cfg = cfg.env_config()
    n_max = max([max(d) for _, d in cfg.curriculum] + list(cfg.il_densities) + [1])
    (out / "config.json").write_text(json.dumps(dataclasses.asdict(cfg), indent=2) + "\n")
    # the value network sees the robot's response estimates only where it tracks them (L2B-SARL)
    response_feature = cfg.response_tracking and env_cfg.beep
    net = ValueNetwork(human_dim=HUMAN_DIM + len(RESPONSE_FIELDS) if response_feature else HUMAN_DIM,
                       self_dim=self_dim(env_cfg))
    heading = env_cfg.unicycle  # unicycle models see their heading (learn.features)
    # one planner configuration for acting and validation
    planner_for = functools.partial(Planner, env_cfg=env_cfg, gamma=cfg.gamma, bf16=cfg.bf16_acting,
                                    closest_only=cfg.closest_only, value_bound=cfg.value_bound,
                                    response_tracking=cfg.response_tracking,
                                    compliance_prior=cfg.compliance_prior, response_pooling=cfg.response_pooling,
                                    beep_outcomes=cfg.beep_outcomes)
    planner = planner_for(net, meta={"policy": cfg.policy, "beta": cfg.beta})
    state = {"episode": 0, "step": 0, "grad_steps": 0, "best_score": -1e9, "wall_time": 0.0, "il": None}
    ckpt = out / "checkpoint.pt"
    blob = torch.load(ckpt, weights_only=False) if resume and ckpt.is_file() else None
    optimizer = adam(net, cfg.rl_lr, None if blob is None else blob["optimizer"])
    if blob is not None:
        net.load_state_dict(blob["net"])
        state = blob["state"]
        gen.set_state(blob["gen"])
        print(f"resumed {out} at episode {state['episode']}")
    wall0 = state["wall_time"]  # wall time of earlier sessions of this run (resume)
    target = copy.deepcopy(net).eval()

    # 1) imitation learning from an ORCA robot --------------------------------------------------
    memory = ReplayMemory(cfg.replay_capacity, n_max, net.human_dim, net.self_dim)
    if state["il"] is None:
        t0 = time.time()
        robots, humans_list, values, outcomes = collect_demonstrations(cfg, env_cfg, planner.discount)
        t1 = time.time()
        losses = []
        if len(values):
            demos = demonstration_states(robots, humans_list, n_max, cfg.compliance_prior if response_feature else None,
                                         heading)
            losses = fit_values(net, demos, values, cfg.il_epochs, cfg.il_lr, cfg.il_batch, gen)
            if cfg.il_in_replay:  # CrowdNav: RL starts from the imitation memory; y = the return
                memory.push(demos, values, demos, np.ones(len(values), dtype=bool))
        target.load_state_dict(net.state_dict())
        state["il"] = {"episodes": cfg.il_episodes, "states": len(values),
                       "orca_success": outcomes.count("success") / max(1, len(outcomes)),
                       "collect_s": round(t1 - t0, 1), "fit_s": round(time.time() - t1, 1), "losses": losses}
        print(f"imitation: {len(values)} states from {cfg.il_episodes} ORCA episodes "
              f"(success {state['il']['orca_success']:.2f}), loss {losses[:1]} -> {losses[-1:]}, "
              f"{time.time() - t0:.0f}s", flush=True)

    # 2) V-learning ------------------------------------------------------------------------------
    # outcomes whose transition has no successor value: y = r (a timeout bootstraps: the state is not terminal)
    ends = ("success", "collision")
    log_path = out / "log.csv"
    new_log = not (resume and log_path.is_file())
    log_file = log_path.open("w" if new_log else "a", newline="")
    log = csv.writer(log_file)
    if new_log:
        log.writerow(["episode", "step", "grad_steps", "epsilon", "success", "collision", "timeout", "beep_freq",
                      "loss", "val_score", "wall_s"])
    case_counter = iter(range(state["episode"] * 7 + 1, 10**9))  # fresh train cases after a resume
    tracking = cfg.response_tracking and env_cfg.beep
    vec = VecWorlds(env_cfg, cfg.num_envs, "train", case_counter,
                    lambda: int(rng.choice(densities_at(cfg, state["episode"]))), n_max,
                    cfg.world_variant if cfg.env_mix else None, planner.new_tracker if tracking else None)
    recent: list[str] = []
    beeps = steps = 0
    loss_val = float("nan")
    bar = Progress(cfg.rl_episodes, progress)
    discount = planner.discount
    t_rl = time.time()
    val_next = (state["episode"] // cfg.val_every + 1) * cfg.val_every
    ckpt_next = (state["episode"] // cfg.checkpoint_every + 1) * cfg.checkpoint_every
    t_act = t_learn = 0.0
    val_start = cfg.val_from * cfg.rl_episodes - 1e-9  # first validated episode (val_from <= 1: the last always is)
    autocast = torch.autocast("cpu", dtype=torch.bfloat16, enabled=cfg.bf16_learning)
    v_net, v_target = net.forward_packed, target.forward_packed  # TD updates on real humans only
    lr_decay = torch.optim.lr_scheduler.LambdaLR(
        optimizer, lambda _: 1.0 - (1.0 - cfg.lr_final_fraction) * min(1.0, state["episode"] / cfg.rl_episodes))
    idx = vec.active  # the train stream never runs out: every world stays active
    obs = vec.observe(idx)

    def response(rows):  # the value network's response features of worlds ``rows`` (None without them)
        return vec.gains(rows) if response_feature else None

    s = (*rotate(obs[0], obs[1], response(idx), heading), obs[2])
    while state["episode"] < cfg.rl_episodes:
        t0 = time.perf_counter()
        robot, humans, mask, t = obs
        gain, verified = vec.gains(idx)  # response estimates (None without response_tracking)
        a = planner.act_batch(robot, humans, mask, t, epsilon_at(cfg, state["episode"]), rng, gain, verified,
                              vec.omegas(idx) if heading else None)
        results, finished = vec.step(idx, planner.actions[a])
        obs = vec.observe(idx)
        s2 = (*rotate(obs[0], obs[1], response(idx), heading), obs[2])
        rewards = np.array([r.reward for r in results])
        terminal = np.array([r.outcome in ends for r in results])
        memory.push(s, rewards, s2, terminal)
        # the next step starts from s2, except in worlds that start a new episode
        restarted = vec.restart_finished(idx)
        if restarted:
            fresh = vec.observe([idx[k] for k in restarted])
            fresh_s = (*rotate(fresh[0], fresh[1], response([idx[k] for k in restarted]), heading), fresh[2])
            for full, part in zip((*obs, *s2), (*fresh, *fresh_s)):
                full[restarted] = part
        s = s2
        beeps += int(sum(r.beep for r in results))
        steps += len(results)
        state["step"] += 1
        for _k, _n, m in finished:
            recent = (recent + [m.outcome])[-200:]
        state["episode"] += len(finished)
        t1 = time.perf_counter()
        t_act += t1 - t0
        # TD updates: y = r + gamma^(dt v_pref) V_target(s') for non-terminal s'
        if len(memory) >= cfg.batch_size:
            net.train()
            for _ in range(cfg.grad_steps_per_step):
                bs, br, bs2, bt = memory.sample(cfg.batch_size, gen)
                with torch.no_grad(), autocast:
                    v2 = v_target(*bs2).float()
                    y = br + discount * v2 * (~bt).float()
                with autocast:
                    pred = v_net(*bs).float()
                loss = torch.nn.functional.mse_loss(pred, y)
                optimizer.zero_grad()
                loss.backward()
                optimizer.step()
                state["grad_steps"] += 1
                if state["grad_steps"] % cfg.target_update_steps == 0:
                    target.load_state_dict(net.state_dict())
            lr_decay.step()
            net.eval()
            loss_val = float(loss.detach())
        t_learn += time.perf_counter() - t1
        rates = {k: recent.count(k) / max(1, len(recent)) for k in ("success", "collision", "timeout")}
        bar.update(min(state["episode"], cfg.rl_episodes),
                   f"eps={epsilon_at(cfg, state['episode']):.2f} S/C/T={rates['success']:.2f}/"
                   f"{rates['collision']:.2f}/{rates['timeout']:.2f} loss={loss_val:.4f}")
        if state["episode"] >= val_next or state["episode"] >= cfg.rl_episodes:
            val_next += cfg.val_every
            # validation plays no part in the training trajectory (own worlds, no shared random stream),
            # so skipping the early ones (val_from) changes only which checkpoints may be selected
            table = None
            if state["episode"] >= val_start:
                table = validate(planner_for(net), cfg, env_cfg)
                if table["score"] > state["best_score"]:
                    state["best_score"] = table["score"]
                    state["best_episode"] = state["episode"]
                    state["best_val"] = table
                    torch.save(net.state_dict(), out / "best_net.pt")
            log.writerow([state["episode"], state["step"], state["grad_steps"],
                          round(epsilon_at(cfg, state["episode"]), 3), rates["success"], rates["collision"],
                          rates["timeout"], beeps / max(1, steps), loss_val, "" if table is None else table["score"],
                          round(wall0 + time.time() - t_start, 1)])
            log_file.flush()
            if table is not None:
                bar.close()
                print(format_table(table, f"validation at episode {state['episode']} (score {table['score']:.3f})"),
                      flush=True)
        if state["episode"] >= ckpt_next:
            ckpt_next += cfg.checkpoint_every
            state["wall_time"] = wall0 + time.time() - t_start
            torch.save({"net": net.state_dict(), "optimizer": optimizer.state_dict(), "state": state,
                        "gen": gen.get_state()}, ckpt)
    bar.close()
    log_file.close()
    rl_s = time.time() - t_rl
    wall = wall0 + time.time() - t_start
    state["wall_time"] = wall

    # 3) select the best validated weights, write the model ---------------------------------------
    if (out / "best_net.pt").is_file():
        net.load_state_dict(torch.load(out / "best_net.pt", weights_only=True))
    planner.bf16 = False
    meta = {"policy": cfg.policy, "beta": cfg.beta, "action_set": len(planner.actions),
            "config": dataclasses.asdict(cfg),
            "commit": commit, "wall_time_s": round(wall, 1), "rl_wall_time_s": round(rl_s, 1),
            "imitation": state["il"], "rl_episodes": state["episode"], "env_steps": int(steps),
            "grad_steps": state["grad_steps"],
            "timing": {"acting_s": round(t_act, 1), "learning_s": round(t_learn, 1),
                       "env_steps_per_s": round(steps / max(t_act, 1e-9), 1),
                       "grad_steps_per_s": round(state["grad_steps"] / max(t_learn, 1e-9), 1)},
            "profile": profile_of(env_cfg),  # the robot this model covers (learn.profile)
            "best_episode": state.get("best_episode"),
            "validation": state.get("best_val"), "torch": torch.__version__,
            "cpu": cpu_info(),  # the host of the session that finished the run
            "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
    path = planner.save(out / "model.pt", meta)
    torch.save({"net": net.state_dict(), "optimizer": optimizer.state_dict(), "state": state,
                "gen": gen.get_state()}, ckpt)
    print(f"wrote {path} ({wall:.0f}s wall, {state['grad_steps']} gradient steps)", flush=True)
    return path
