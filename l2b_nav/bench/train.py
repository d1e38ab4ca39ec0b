"""``bench train``: environment steps/s and gradient steps/s of the training loop itself, with the TD
updates on the padded batch (the default) and packed (``pack_humans``: real humans only), alternating
run by run so that both see the same machine load."""
from __future__ import annotations

import json
import statistics
import tempfile
import time
from pathlib import Path

from ..learn.train import DEFAULT_CONFIG, TrainConfig, adam, train

TD_STEPS = 40  # TD updates per timing of td_step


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
    counts = torch.tensor([5, 10, 15, 20])[torch.randint(0, 4, (100,))]
    mask = torch.arange(20)[None] < counts[:, None]
    batch = (torch.randn(100, SELF_DIM), torch.randn(100, 20, 9) * mask[..., None], mask)
    forms = {"shipped": lambda m, *a: m(*a), "packed": lambda m, *a: m.forward_packed(*a),
             "joint_reference": joint_forward}

    def one(form) -> None:
        with torch.no_grad():
            y = 0.9 * form(target, *batch)
        loss = torch.nn.functional.mse_loss(form(net, *batch), y)
        opt.zero_grad()
        loss.backward()
        opt.step()

    times = {k: [] for k in forms}
    for _ in range(repeats):
        for key, form in forms.items():
            for _ in range(5):
                one(form)
            t0 = time.perf_counter()
            for _ in range(steps):
                one(form)
            times[key].append(1e3 * (time.perf_counter() - t0) / steps)
    out = {f"{k}_ms": statistics.median(v) for k, v in times.items()}
    out["speedup"] = statistics.median(b / a for a, b in zip(times["shipped"], times["joint_reference"]))
    out["packed_speedup"] = statistics.median(a / b for a, b in zip(times["shipped"], times["packed"]))
    out["runs"] = times
    return out


def _loop(seed: int, episodes: int, pack: bool) -> dict:
    """One short run of the real training loop (default config, fewer episodes): its timing fields."""
    cfg = TrainConfig.load(DEFAULT_CONFIG, seed=seed, il_episodes=20, il_epochs=1, rl_episodes=episodes,
                           final_eval_cases=0, val_every=10**6, pack_humans=pack)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        train(cfg, Path(tmp), progress=False)
        wall = time.perf_counter() - t0
        meta = json.loads((Path(tmp) / "model.json").read_text())
    per_step_ms = 1e3 * meta["timing"]["learning_s"] / max(meta["grad_steps"], 1)
    return meta["timing"] | {"env_steps": meta["env_steps"], "grad_steps": meta["grad_steps"],
                             "ms_per_grad_step": round(per_step_ms, 2), "wall_s": round(wall, 1)}


KEYS = ("env_steps_per_s", "grad_steps_per_s", "acting_s", "learning_s", "ms_per_grad_step", "wall_s")


def run(repeats: int = 3, quick: bool = False) -> dict:
    """Short runs of the real training loop, padded and packed alternately; medians reported."""
    episodes = 64 if quick else 400
    rows: dict[str, list[dict]] = {"padded": [], "packed": []}
    for r in range(repeats):
        for mode in (("padded", "packed") if r % 2 == 0 else ("packed", "padded")):  # no order bias on a drifting host
            rows[mode].append(_loop(r, episodes, mode == "packed"))
            print(f"run {r} {mode}: {rows[mode][-1]}", flush=True)
    result = {key: statistics.median(row[key] for row in rows["padded"]) for key in KEYS}
    result["packed"] = {key: statistics.median(row[key] for row in rows["packed"]) for key in KEYS}
    # packed and padded runs act alike but not bit for bit, so compare per TD update, run by run
    result["packed"]["td_speedup"] = statistics.median(
        a["ms_per_grad_step"] / b["ms_per_grad_step"] for a, b in zip(rows["padded"], rows["packed"]))
    result["td_step"] = td_step(max(repeats, 3), 10 if quick else TD_STEPS)
    cfg = TrainConfig.load(DEFAULT_CONFIG)
    result.update({"repeats": repeats, "rl_episodes": episodes, "num_envs": cfg.num_envs,
                   "batch_size": cfg.batch_size, "grad_steps_per_step": cfg.grad_steps_per_step,
                   "runs": rows["padded"], "packed_runs": rows["packed"]})
    print(f"training loop (median of {repeats}): {result['env_steps_per_s']:.0f} env steps/s while acting, "
          f"{result['grad_steps_per_s']:.0f} gradient steps/s (batch {cfg.batch_size}) while learning; "
          f"pack_humans: {result['packed']['grad_steps_per_s']:.0f} gradient steps/s, "
          f"{result['packed']['td_speedup']:.2f}x per TD update")
    td = result["td_step"]
    print(f"TD update (batch 100, N 5-20 padded to 20): {td['shipped_ms']:.2f} ms shipped, "
          f"{td['packed_ms']:.2f} ms packed ({td['packed_speedup']:.2f}x), "
          f"{td['joint_reference_ms']:.2f} ms joint-state reference (shipped {td['speedup']:.2f}x its speed)")
    return result
