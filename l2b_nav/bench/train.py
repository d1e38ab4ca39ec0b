"""``bench train``: environment steps/s and gradient steps/s of the training loop itself."""
from __future__ import annotations

import json
import statistics
import tempfile
from pathlib import Path

from ..learn.train import DEFAULT_CONFIG, TrainConfig, train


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
    result.update({"repeats": repeats, "rl_episodes": episodes, "num_envs": cfg.num_envs,
                   "batch_size": cfg.batch_size, "grad_steps_per_step": cfg.grad_steps_per_step, "runs": rows})
    print(f"training loop (median of {repeats}): {result['env_steps_per_s']:.0f} env steps/s while acting, "
          f"{result['grad_steps_per_s']:.0f} gradient steps/s (batch {cfg.batch_size}) while learning")
    return result
