"""``bench train``: environment steps/s and gradient steps/s of the training loop itself, with the TD
updates (on real humans only, ``forward_packed``) in batches of 100 and in larger batches (half as many
updates of twice the batch, the same samples per environment step; the training default)
in bf16 (``LOOPS["large_batch"]``) and in fp32 (``large_batch_fp32``: what ``bf16_*: auto`` runs on a CPU
without bf16 in hardware), alternating run by run so that every variant sees the same machine load. The
figures carry the CPU's kernel level and whether it has bf16 (``cpu``): they depend on it. Every variant but
the fp32 one acts in bf16, so on a CPU without bf16 the headline acting rate is of emulated bf16 and the fp32
variant's ``env_steps_per_s`` is what a default run acts at."""
from __future__ import annotations

import json
import statistics
import tempfile
import time
from pathlib import Path

from ..learn.train import DEFAULT_CONFIG, TrainConfig, adam, cpu_info, train

TD_STEPS = 40  # TD updates per timing of td_step
# the TD-update settings of each timed variant (the rest is config/train.yaml)
PADDED = {"bf16_learning": False, "batch_size": 100, "grad_steps_per_step": 4, "target_update_steps": 500}
LARGE = {"bf16_learning": True, "batch_size": 200, "grad_steps_per_step": 2, "target_update_steps": 250}
# acting in bf16 in every variant but the fp32 one (the acting pass is not what they compare)
LOOPS = {"batch100": {**PADDED, "bf16_acting": True},
         "large_batch": {**LARGE, "bf16_acting": True},
         "large_batch_fp32": {**LARGE, "bf16_learning": False, "bf16_acting": False}}


def td_step(repeats: int, steps: int = TD_STEPS) -> dict:
    """Milliseconds per TD update (target pass, forward, backward, Adam; batch 100, N in {5, 10, 15, 20}
    padded to 20, one thread) with the shipped network, with its packed form (``forward_packed``, the
    per-human layers on real humans only) and with its joint-state reference form
    (``network.joint_forward``, mlp1 on the concatenated [s, h_i]), interleaved in the same run."""
    import copy

    import torch

    from ..learn.features import SELF_DIM
    from ..learn.network import ValueNetwork, joint_forward

    torch.set_num_threads(1)
    torch.manual_seed(0)
    net = ValueNetwork(human_dim=9)
    target = copy.deepcopy(net)
    opt = adam(net, 1e-3)
    def batch_of(size: int):
        counts = torch.tensor([5, 10, 15, 20])[torch.randint(0, 4, (size,))]
        mask = torch.arange(20)[None] < counts[:, None]
        return torch.randn(size, SELF_DIM), torch.randn(size, 20, 9) * mask[..., None], mask

    batch, large = batch_of(PADDED["batch_size"]), batch_of(LARGE["batch_size"])
    packed = lambda m, *a: m.forward_packed(*a)  # noqa: E731
    forms = {"shipped": (lambda m, *a: m(*a), batch, False), "packed": (packed, batch, False),
             "joint_reference": (joint_forward, batch, False), "large_batch": (packed, large, True),
             "large_batch_fp32": (packed, large, False)}

    def one(form, data, bf16) -> None:
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
            with torch.no_grad():
                y = 0.9 * form(target, *data).float()
            pred = form(net, *data).float()
        loss = torch.nn.functional.mse_loss(pred, y)
        opt.zero_grad()
        loss.backward()
        opt.step()

    times = {k: [] for k in forms}
    for _ in range(repeats):
        for key, form in forms.items():
            for _ in range(5):
                one(*form)
            t0 = time.perf_counter()
            for _ in range(steps):
                one(*form)
            times[key].append(1e3 * (time.perf_counter() - t0) / steps)
    out = {f"{k}_ms": statistics.median(v) for k, v in times.items()}
    out["speedup"] = statistics.median(b / a for a, b in zip(times["shipped"], times["joint_reference"]))
    out["packed_speedup"] = statistics.median(a / b for a, b in zip(times["shipped"], times["packed"]))
    # the same samples per environment step: 4 updates of 100 against 2 of 200
    ratio = PADDED["grad_steps_per_step"] / LARGE["grad_steps_per_step"]
    for form in ("large_batch", "large_batch_fp32"):
        out[f"{form}_speedup"] = statistics.median(a * ratio / b for a, b in zip(times["shipped"], times[form]))
    out["runs"] = times
    return out


def _loop(seed: int, episodes: int, settings: dict) -> dict:
    """One short run of the real training loop (default config with ``settings``, fewer episodes): its timing
    fields, with the learning time per batched environment step (the same samples in every variant)."""
    cfg = TrainConfig.load(DEFAULT_CONFIG, seed=seed, il_episodes=20, il_epochs=1, rl_episodes=episodes,
                           final_eval_cases=0, val_every=10**6, **settings)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        train(cfg, Path(tmp), progress=False)
        wall = time.perf_counter() - t0
        meta = json.loads((Path(tmp) / "model.json").read_text())
    per_step_ms = 1e3 * meta["timing"]["learning_s"] / max(meta["grad_steps"], 1)
    per_env_step_ms = 1e3 * meta["timing"]["learning_s"] / max(meta["env_steps"] / cfg.num_envs, 1)
    return meta["timing"] | {"env_steps": meta["env_steps"], "grad_steps": meta["grad_steps"],
                             "ms_per_grad_step": round(per_step_ms, 2),
                             "learning_ms_per_env_step": round(per_env_step_ms, 2), "wall_s": round(wall, 1)}


KEYS = ("env_steps_per_s", "grad_steps_per_s", "acting_s", "learning_s", "ms_per_grad_step",
        "learning_ms_per_env_step", "wall_s")


def run(repeats: int = 3, quick: bool = False) -> dict:
    """Short runs of the real training loop, each variant of :data:`LOOPS` in turn (the order rotates from
    repeat to repeat); medians reported, speed-ups taken run by run against the batch-100 run of the same repeat."""
    episodes = 64 if quick else 400
    names = list(LOOPS)
    rows: dict[str, list[dict]] = {k: [] for k in names}
    for r in range(repeats):
        for mode in names[r % len(names):] + names[:r % len(names)]:  # no order bias on a drifting host
            rows[mode].append(_loop(r, episodes, LOOPS[mode]))
            print(f"run {r} {mode}: {rows[mode][-1]}", flush=True)
    result = {key: statistics.median(row[key] for row in rows["batch100"]) for key in KEYS}
    for mode in names[1:]:
        result[mode] = {key: statistics.median(row[key] for row in rows[mode]) for key in KEYS}
        result[mode]["settings"] = LOOPS[mode]
        # the variants act alike but not bit for bit, so compare per update (same batch) / per env step, run by run
        if LOOPS[mode]["batch_size"] == PADDED["batch_size"]:
            result[mode]["td_speedup"] = statistics.median(
                a["ms_per_grad_step"] / b["ms_per_grad_step"] for a, b in zip(rows["batch100"], rows[mode]))
        result[mode]["learning_speedup"] = statistics.median(
            a["learning_ms_per_env_step"] / b["learning_ms_per_env_step"] for a, b in zip(rows["batch100"], rows[mode]))
    result["td_step"] = td_step(max(repeats, 3), 10 if quick else TD_STEPS)
    cfg = TrainConfig.load(DEFAULT_CONFIG)
    result.update({"cpu": cpu_info(), "repeats": repeats, "rl_episodes": episodes, "num_envs": cfg.num_envs,
                   "settings": LOOPS["batch100"],
                   "runs": rows["batch100"], **{f"{m}_runs": rows[m] for m in names[1:]}})
    print(f"training loop (median of {repeats}): {result['env_steps_per_s']:.0f} env steps/s while acting, "
          f"{result['grad_steps_per_s']:.0f} gradient steps/s (batch {PADDED['batch_size']}) while learning; "
          f"large batches: "
          f"{result['large_batch']['learning_speedup']:.2f}x the learning per environment step in bf16, "
          f"{result['large_batch_fp32']['learning_speedup']:.2f}x in fp32 (this CPU: {result['cpu']})")
    td = result["td_step"]
    print(f"TD update (batch 100, N 5-20 padded to 20): {td['shipped_ms']:.2f} ms shipped, "
          f"{td['packed_ms']:.2f} ms packed ({td['packed_speedup']:.2f}x), "
          f"{td['joint_reference_ms']:.2f} ms joint-state reference (shipped {td['speedup']:.2f}x its speed); "
          f"batch 200 packed: {td['large_batch_ms']:.2f} ms bf16 ({td['large_batch_speedup']:.2f}x per 400 samples), "
          f"{td['large_batch_fp32_ms']:.2f} ms fp32 ({td['large_batch_fp32_speedup']:.2f}x)")
    return result
