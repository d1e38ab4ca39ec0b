"""``bench train``: environment steps/s and gradient steps/s of the training loop itself."""
from __future__ import annotations

import json
import statistics
import tempfile
import time
from pathlib import Path

from ..learn.train import DEFAULT_CONFIG, TrainConfig, train

TD_STEPS = 40  # TD updates per timing of td_step


def td_step(repeats: int, steps: int = TD_STEPS) -> dict:
    """Milliseconds per TD update (target pass, forward, backward, Adam; batch 100, N in {5, 10, 15, 20}
    padded to 20, one thread) with the shipped network and with its joint-state reference form
    (``network.joint_forward``, mlp1 on the concatenated [s, h_i]), interleaved in the same run."""
    import copy

    import torch

    from ..learn.features import SELF_DIM
    from ..learn.network import ValueNetwork, joint_forward

    torch.set_num_threads(1)
    torch.manual_seed(0)
    net = ValueNetwork(human_dim=9)
    target = copy.deepcopy(net)
    opt = torch.optim.Adam(net.parameters(), lr=1e-3)
    counts = torch.tensor([5, 10, 15, 20])[torch.randint(0, 4, (100,))]
    mask = torch.arange(20)[None] < counts[:, None]
    batch = (torch.randn(100, SELF_DIM), torch.randn(100, 20, 9) * mask[..., None], mask)
    forms = {"shipped": lambda m, *a: m(*a), "joint_reference": joint_forward}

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
    out["runs"] = times
    return out


def run(repeats: int = 3, quick: bool = False) -> dict:
    """Short runs of the real training loop (default config, fewer episodes); medians reported."""
    episodes = 64 if quick else 400
    rows = []
    for r in range(repeats):
        cfg = TrainConfig.load(DEFAULT_CONFIG, seed=r, il_episodes=20, il_epochs=1, rl_episodes=episodes,
                               final_eval_cases=0, val_every=10**6)
        with tempfile.TemporaryDirectory() as tmp:
            train(cfg, Path(tmp), progress=False)
            meta = json.loads((Path(tmp) / "model.json").read_text())
        rows.append(meta["timing"] | {"env_steps": meta["env_steps"], "grad_steps": meta["grad_steps"]})
        print(f"run {r}: {rows[-1]}")
    result = {key: statistics.median(row[key] for row in rows)
              for key in ("env_steps_per_s", "grad_steps_per_s", "acting_s", "learning_s")}
    result["td_step"] = td_step(max(repeats, 3), 10 if quick else TD_STEPS)
    result.update({"repeats": repeats, "rl_episodes": episodes, "num_envs": cfg.num_envs,
                   "batch_size": cfg.batch_size, "grad_steps_per_step": cfg.grad_steps_per_step, "runs": rows})
    print(f"training loop (median of {repeats}): {result['env_steps_per_s']:.0f} env steps/s while acting, "
          f"{result['grad_steps_per_s']:.0f} gradient steps/s (batch {cfg.batch_size}) while learning")
    td = result["td_step"]
    print(f"TD update (batch 100, N 5-20 padded to 20): {td['shipped_ms']:.2f} ms shipped, "
          f"{td['joint_reference_ms']:.2f} ms joint-state reference: {td['speedup']:.2f}x")
    return result
