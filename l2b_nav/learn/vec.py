"""A batch of independent worlds stepped together (training and validation rollouts)."""
from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..sim.config import EnvConfig
from ..sim.metrics import episode_dict
from ..sim.scenario import case_rng, circle_crossing
from ..sim.world import World
from .planner import pad_humans


class VecWorlds:
    """``num`` worlds; a finished world restarts on the next case of its seed stream.

    ``density`` returns the number of humans of each new episode; ``cases`` is an iterator of
    case indices (so train, validation and test episodes come from disjoint, fixed streams).
    ``variant(case)`` returns environment overrides of that case's world (e.g. a compliance);
    ``tracker`` makes one :class:`~l2b_nav.learn.response.ResponseTracker` per world (the planner's
    ``new_tracker``), fed with every decision and observation of its world. The robots see what their world's
    people sensor gives (``World.observe``: every exact state with the ideal sensor), read once per step.
    """

    def __init__(self, cfg: EnvConfig, num: int, stream: str, cases, density: Callable[[], int], n_max: int,
                 variant: Callable[[int], dict] | None = None, tracker: Callable | None = None):
        self.cfg, self.stream, self.cases, self.density, self.n_max = cfg, stream, iter(cases), density, n_max
        self.variant = variant
        self.worlds: list[World | None] = [None] * num
        self.seen: list[tuple | None] = [None] * num  # each world's latest observation: (humans (M, 5), ids (M,))
        self.trackers = [tracker() for _ in range(num)] if tracker is not None else None
        self.case_of = [-1] * num
        for i in range(num):
            self._restart(i)

    def _restart(self, i: int) -> None:
        k = next(self.cases, None)
        if k is None:
            self.worlds[i] = None
            return
        cfg = self.cfg.replace(num_humans=int(self.density()), **(self.variant(k) if self.variant else {}))
        if self.trackers is not None:
            self.trackers[i].reset()
        self.worlds[i] = World(cfg, circle_crossing(cfg, case_rng(self.stream, k)))
        self._look(i)
        self.case_of[i] = k

    def _look(self, i: int) -> None:
        """World ``i``'s observation now (once per step: a sensor's tracker moves on with every reading)."""
        humans, ids = self.worlds[i].observe()
        self.seen[i] = (humans, np.arange(len(humans)) if ids is None else ids)

    @property
    def active(self) -> list[int]:
        return [i for i, w in enumerate(self.worlds) if w is not None]

    def observe(self, idx: list[int]):
        """(robot (B, 10), humans (B, n_max, 5), mask (B, n_max), t (B,)) of worlds ``idx``."""
        ws = [self.worlds[i] for i in idx]
        humans, mask = pad_humans([self.seen[i][0] for i in idx], self.n_max)
        return np.stack([w.robot_state() for w in ws]), humans, mask, np.array([w.time for w in ws])

    def omegas(self, idx: list[int]) -> np.ndarray:
        """(B,) the robots' current turn rates (unicycle; the lookahead reads them with angular_accel_max)."""
        return np.array([self.worlds[i].robot_omega for i in idx])

    def gains(self, idx: list[int]):
        """Response estimates (gain, verified), each (B, n_max), of worlds ``idx``; (None, None)
        without trackers."""
        if self.trackers is None:
            return None, None
        gain = np.ones((len(idx), self.n_max))
        verified = np.ones((len(idx), self.n_max), dtype=bool)
        for row, i in enumerate(idx):
            g, v = self.trackers[i].gains(self.seen[i][1])
            gain[row, :len(g)], verified[row, :len(v)] = g, v
        return gain, verified

    def step(self, idx: list[int], commands: np.ndarray):
        """Step worlds ``idx`` with rows (u0, u1, beep) (``World.step``); returns (results, finished metrics list)."""
        rows = np.asarray(commands, dtype=float).reshape(-1, 3)
        steps = zip(idx, rows[:, 0].tolist(), rows[:, 1].tolist(), (rows[:, 2] > 0.5).tolist())
        if self.trackers is not None:
            return self._step_tracked(steps)
        worlds, results, finished = self.worlds, [], []
        for i, vx, vy, beep in steps:
            w = worlds[i]
            results.append(w.step(vx, vy, beep))
            self._look(i)
            if w.done:
                finished.append((self.case_of[i], w.crowd.n, w.metrics))
        return results, finished

    def _step_tracked(self, steps):
        """:meth:`step` with every world's tracker fed its decision and what followed."""
        results, finished = [], []
        for i, vx, vy, beep in steps:
            w, tracker = self.worlds[i], self.trackers[i]
            # the beep's front faces the step's motion: a unicycle's chord velocity (World.motion)
            mx, my = w.motion(vx, vy)[1] if w.cfg.unicycle else (vx, vy)
            tracker.record(w.robot_state(), *self.seen[i], mx, my, beep)
            results.append(w.step(vx, vy, beep))
            self._look(i)  # the final state too: its response features enter s' of the transition
            tracker.observe(*self.seen[i])
            if w.done:
                finished.append((self.case_of[i], w.crowd.n, w.metrics))
        return results, finished

    def restart_finished(self, idx: list[int]) -> list[int]:
        """Restart the finished worlds among ``idx``; returns their positions within ``idx``."""
        restarted = []
        for pos, i in enumerate(idx):
            if self.worlds[i] is not None and self.worlds[i].done:
                self._restart(i)
                restarted.append(pos)
        return restarted


# -- batched evaluation (training-time validation) --------------------------------------------
def run_batched(planner, base_cfg: EnvConfig, densities: list[int], cases: list[int], stream: str = "val",
                num_envs: int = 64, variant=None) -> dict[int, list[dict]]:
    """Greedy episodes of all (N, case) pairs, many worlds per forward pass (fast, not bit-exact).
    ``variant(case)``: environment overrides of a case's world."""
    out: dict[int, list[dict]] = {}
    tracking = getattr(planner, "response_tracking", False) and base_cfg.beep
    for n in densities:
        vec = VecWorlds(base_cfg, min(num_envs, len(cases)), stream, list(cases), lambda n=n: n, max(n, 1),
                        variant, planner.new_tracker if tracking else None)
        eps = []
        while vec.active:
            idx = vec.active
            robot, humans, mask, t = vec.observe(idx)
            gain, verified = vec.gains(idx)
            a = planner.act_batch(robot, humans, mask, t, gain=gain, verified=verified,
                                  omega=vec.omegas(idx) if base_cfg.unicycle else None)
            _, finished = vec.step(idx, planner.actions[a])
            eps.extend(episode_dict(k, m) for k, _, m in finished)
            vec.restart_finished(idx)
        out[n] = sorted(eps, key=lambda e: e["case"])
    return out


