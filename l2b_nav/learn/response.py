"""Who reacts to a beep? A per-pedestrian estimate from what the robot observed after its beeps.

The planner's crowd predictor assumes a beeped pedestrian steps aside (``sim.beep.react``). Real
people may not: they wear headphones, are slow to turn or are boxed in. After each beep the robot
compares the velocity it then observes for every pedestrian the beep reached with the velocity
that pedestrian had before it was beeped, projected on the escape direction, and divides by the
push the reaction model predicts. That ratio, clipped to [0, 1], is one observation of the
pedestrian's response; the estimate is their mean with a prior of ``prior`` worth
``pseudo_count`` observations. With ``pooling`` > 0 that prior is itself learnt from the crowd: a
pedestrian not yet observed gets the mean response of all observations so far, with ``prior`` worth
``pooling`` observations (a crowd in which nobody answered the first beeps is expected not to answer
the next ones either, and one that answered is expected to). The planner scales the predicted
reaction by the estimate and, with ``safe_beep``, checks the step for collisions as if pedestrians it
has not yet seen respond did not react at all (``predictor.predict``).

Only observations are used (positions and velocities by pedestrian id), so the same code runs in
training, in the evaluator and in the ROS policy node (``/humans`` carries ids).
"""
from __future__ import annotations

import numpy as np

from ..sim import beep as beep_model
from ..sim.config import EnvConfig

#: predicted pushes below this [m/s] along the escape direction carry no information
MIN_PUSH = 0.1


class ResponseTracker:
    """Per-id response estimate of one robot's pedestrians over one episode."""

    def __init__(self, cfg: EnvConfig, prior: float = 1.0, pseudo_count: float = 0.25, pooling: float = 0.0):
        if not 0.0 <= prior <= 1.0:
            raise ValueError(f"compliance prior={prior!r} is invalid: expected a number in [0, 1]")
        check_pooling(pooling)
        self.cfg, self.prior, self.pseudo_count, self.pooling = cfg, float(prior), float(pseudo_count), float(pooling)
        self.reset()

    def reset(self) -> None:
        """A new episode: nobody has been observed yet."""
        self._free: dict[int, tuple] = {}  # id -> last velocity (vx, vy) observed after a step without a beep on them
        self._n: dict[int, int] = {}  # id -> observations of a response
        self._sum: dict[int, float] = {}  # id -> sum of observed responses in [0, 1]
        self._pending: list[tuple[int, tuple, tuple, float]] = []  # (id, unit, v_before, full push)

    def observe(self, humans: np.ndarray, ids: np.ndarray) -> None:
        """A new observation (N, 5) with ids (N,): score the response to the last beep, if any."""
        # plain Python floats: a decision allocates no small arrays here (the ROS node's latency tail)
        vel = dict(zip(np.asarray(ids).tolist(), zip(humans[:, 2].tolist(), humans[:, 3].tolist())))
        beeped = set()
        for pid, unit, v_before, full in self._pending:
            beeped.add(pid)
            v = vel.get(pid)
            if v is None:
                continue
            r = ((v[0] - v_before[0]) * unit[0] + (v[1] - v_before[1]) * unit[1]) / full
            self._n[pid] = self._n.get(pid, 0) + 1
            self._sum[pid] = self._sum.get(pid, 0.0) + min(1.0, max(0.0, r))
        self._pending = []
        if beeped:
            vel = {pid: v for pid, v in vel.items() if pid not in beeped}  # those were shaped by a beep
        self._free.update(vel)

    def crowd_prior(self) -> float:
        """The estimate of a pedestrian never observed: ``prior``, or with ``pooling`` the crowd's mean
        observed response with ``prior`` worth ``pooling`` observations."""
        if self.pooling <= 0.0 or not self._n:
            return self.prior
        return (self.pooling * self.prior + sum(self._sum.values())) / (self.pooling + sum(self._n.values()))

    def gains(self, ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(estimate in [0, 1], observed at least once) per id."""
        k0, p0 = self.pseudo_count, self.crowd_prior()
        ids = np.asarray(ids).tolist()
        if not self._n:  # nobody scored yet (most decisions): everyone at the prior
            return np.full(len(ids), (k0 * p0) / k0), np.zeros(len(ids), dtype=bool)
        n = np.array([self._n.get(i, 0) for i in ids], dtype=float)
        s = np.array([self._sum.get(i, 0.0) for i in ids], dtype=float)
        return (k0 * p0 + s) / (k0 + n), n > 0

    def record(self, robot: np.ndarray, humans: np.ndarray, ids: np.ndarray, vx: float, vy: float,
               beep: bool) -> None:
        """The decision taken on this observation: remember whom a beep reached, to score them next."""
        if beep:
            self._pending += [(int(ids[i]), u, b, f) for i, u, b, f in self.scored(robot, humans, ids, vx, vy)]

    def scored(self, robot: np.ndarray, humans: np.ndarray, ids: np.ndarray, vx: float,
               vy: float) -> list[tuple[int, list, list, float]]:
        """Whom a beep sent with velocity (vx, vy) on this observation would score next: (row, escape unit,
        velocity before, predicted push) of each pedestrian it reaches with a push of at least :data:`MIN_PUSH`."""
        if len(humans) == 0:
            return []
        pos, goal = robot[0:2], robot[5:7]
        front = beep_model.front_direction(np.array([vx, vy]), goal - pos)
        mask, d, unit = beep_model.affected(humans[:, 0:2], pos, front, self.cfg.beep_range, self.cfg.beep_zone)
        if not mask.any():
            return []
        rows = np.flatnonzero(mask)
        before = np.array([self._free.get(int(ids[i]), tuple(humans[i, 2:4])) for i in rows],
                          dtype=float).reshape(-1, 2)
        full = beep_model.respond(before, mask[rows], d[rows], unit[rows], self.cfg.beep_range, self.cfg.reaction,
                                  self.cfg.escape_speed)
        push = np.einsum("nk,nk->n", full - before, unit[rows])
        return [(i, u, b, f) for i, u, b, f in zip(rows.tolist(), unit[rows].tolist(), before.tolist(), push.tolist())
                if f >= MIN_PUSH]


def check_pooling(value) -> None:
    """``pooling`` is a finite number >= 0 (0: each pedestrian's estimate starts at the fixed prior)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0.0 <= float(value) < float("inf"):
        raise ValueError(f"response_pooling={value!r} is invalid: expected a number >= 0 (0 = off; e.g. 1.0)")


def default_ids(humans: np.ndarray, ids) -> np.ndarray:
    """Pedestrian ids of an observation: the given ones, else the row indices (simulator order)."""
    if ids is None:
        return np.arange(len(humans))
    ids = np.asarray(ids).reshape(-1)
    if len(ids) != len(humans):
        raise ValueError(f"{len(ids)} ids for {len(humans)} pedestrians; expected one id per pedestrian")
    return ids
