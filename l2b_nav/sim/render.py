"""Trajectory figures in the paper's style (Fig. 4): grey humans, orange robot, beep rings."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

ROBOT_COLOR = "tab:orange"
HUMAN_COLOR = "0.55"


def draw(world, ax=None, label_every: int = 8, title: str | None = None):
    """Draw the recorded trajectory of ``world`` (created with ``record=True``)."""
    traj = world.metrics.trajectory
    if not traj:
        raise ValueError("no trajectory recorded: create the World with record=True")
    cfg = world.cfg
    fig = None
    if ax is None:
        fig, ax = plt.subplots(figsize=(5, 5), dpi=100)
    times = [t for t, *_ in traj]
    robot = np.array([p for _, p, _, _ in traj])
    humans = np.array([h for _, _, h, _ in traj])  # (T, N, 2)
    for k, (t, p, h, beep) in enumerate(traj):
        ax.add_patch(plt.Circle(p, cfg.robot_radius, color=ROBOT_COLOR, alpha=0.6, lw=0))
        if beep:
            ax.add_patch(plt.Circle(p, cfg.beep_range, fill=False, ec=ROBOT_COLOR, lw=1.2))
        for q in h:
            ax.add_patch(plt.Circle(q, world.cfg.human_radius, color=HUMAN_COLOR, alpha=0.25, lw=0))
        if k % label_every == 0:
            ax.text(p[0] + 0.3, p[1], f"{t:.1f}", fontsize=6, color=ROBOT_COLOR)
    ax.plot(robot[:, 0], robot[:, 1], color=ROBOT_COLOR, lw=1)
    if humans.size:
        for i in range(humans.shape[1]):
            ax.plot(humans[:, i, 0], humans[:, i, 1], color=HUMAN_COLOR, lw=0.6)
    ax.plot(*world.robot_goal, marker="*", color="red", ms=12, ls="")
    lim = cfg.circle_radius + 1.5
    ax.set_xlim(-lim, lim)
    ax.set_ylim(-lim, lim)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    m = world.metrics
    ax.set_title(title or f"N={world.crowd.n} {m.outcome or 'running'} t={times[-1]:.2f}s beeps={m.beeps}",
                 fontsize=9)
    return fig


def save_png(world, path: str | Path, **kwargs) -> Path:
    """Write the episode's trajectory figure to a PNG file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig = draw(world, **kwargs)
    fig.savefig(path, bbox_inches="tight")
    plt.close(fig)
    return path


def render_rgb(world) -> np.ndarray:
    fig = draw(world)
    fig.canvas.draw()
    img = np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
    plt.close(fig)
    return img
