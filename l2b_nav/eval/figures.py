"""The report's figures (matplotlib, Agg): Fig. 4 (beep frequency and success against N per beta), the
episodes of Fig. 5 and 6 drawn from ``trajectories.json``, and the crowd's cost against beta."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .sources import DENSITIES, Record, group
from .stats import stat


class Replay:
    """What sim.render.draw reads from a World, rebuilt from a trajectories.json episode."""

    def __init__(self, ep: dict):
        from types import SimpleNamespace

        from ..sim.config import EnvConfig

        self.cfg = EnvConfig.from_dict(ep["env"])
        self.robot_goal = np.array(ep["goal"])
        self.crowd = SimpleNamespace(n=ep["N"])
        traj = [(t, np.array(p), np.array(h).reshape(-1, 2), b) for t, p, h, b in ep["trajectory"]]
        self.metrics = SimpleNamespace(trajectory=traj, outcome=ep["outcome"], beeps=ep["beeps"])


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def fig4(records: list[Record], worlds: list[str], betas: list[float], out: Path) -> Path:
    plt = _plt()
    fig, axes = plt.subplots(len(worlds), 2, figsize=(9, 3.3 * len(worlds)), dpi=110, squeeze=False)
    xs = [int(n) for n in DENSITIES]
    for row, world in enumerate(worlds):
        for col, (key, label) in enumerate((("beep_frequency", "(a) path-clearing frequency [%]"),
                                            ("success", "(b) success rate [%]"))):
            ax = axes[row][col]
            for beta in betas:
                recs = group(records, "l2b_sarl", beta, world)
                stats = [stat(recs, n, key) for n in DENSITIES]
                if not any(stats):
                    continue
                x = [x for x, s in zip(xs, stats) if s]
                mean = [100 * s["mean"] for s in stats if s]
                line, = ax.plot(x, mean, marker="o", label=f"β={beta:g} ({len(recs)} seed{'s' * (len(recs) > 1)})")
                if len(recs) > 1:
                    ax.fill_between(x, [100 * s["min"] for s in stats if s], [100 * s["max"] for s in stats if s],
                                    color=line.get_color(), alpha=0.18, lw=0)
            ax.set_xticks(xs)
            ax.set_xlabel("number of pedestrians N")
            ax.set_title(f"{label}\nworld: {world}", fontsize=9)
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7)
    return _save(fig, out / "fig4_beta.png")


def draw_episodes(episodes: list[dict], ncols: int, path: Path, titles: list[str]) -> Path:
    from ..sim.render import draw

    plt = _plt()
    nrows = math.ceil(len(episodes) / ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(3.6 * ncols, 3.8 * nrows), dpi=100, squeeze=False)
    for ax, ep, title in zip(axes.flat, episodes, titles):
        draw(Replay(ep), ax=ax, title=title)
        ax.set_xlabel("")
        ax.set_ylabel("")
    for ax in list(axes.flat)[len(episodes):]:
        ax.axis("off")
    return _save(fig, path)


def _save(fig, path: Path) -> Path:
    """Lay out, write and close one figure."""
    plt = _plt()
    fig.tight_layout()
    fig.savefig(path, bbox_inches="tight")
    plt.close(fig)
    return path


def crowd_cost_figure(records: list[Record], betas: list[float], out: Path) -> Path | None:
    keys = [("crowd_delay", "crowd delay (s per episode)"), ("human_overlaps", "human overlaps (per episode)"),
            ("reactions", "beep reactions (per episode)")]
    if not any(stat(group(records, "l2b_sarl", b), n, k) for b in betas for n in DENSITIES for k, _ in keys):
        return None
    plt = _plt()
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.3), dpi=110)
    for ax, (key, label) in zip(axes, keys):
        for n in DENSITIES:
            pts = [(b, stat(group(records, "l2b_sarl", b), n, key)) for b in betas]
            pts = [(b, s) for b, s in pts if s]
            if not pts:
                continue
            ax.errorbar([b for b, _ in pts], [s["mean"] for _, s in pts],
                        yerr=[[s["mean"] - s["min"] for _, s in pts], [s["max"] - s["mean"] for _, s in pts]],
                        marker="o", capsize=3, label=f"N={n}")
        ax.set_xlabel("β")
        ax.set_title(label, fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    return _save(fig, out / "crowd_cost.png")
