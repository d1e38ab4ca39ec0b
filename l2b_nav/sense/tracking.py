"""Velocities of pedestrians from a detector that reports positions only (ROS-free: the policy node and the
simulated sensor of ``sense.sensor`` share it).

A leg or person detector publishes x, y (perhaps an id) per pedestrian and no velocity. The planner
needs velocities, so :class:`VelocityEstimator` tracks consecutive clouds: by id when the
cloud has ids, else by nearest neighbour (greedy, closest pairs first, within the distance a
pedestrian can walk at ``max_speed`` between the two clouds). A pedestrian seen for the first time
(or after more than ``forget_s`` unseen) gets velocity 0. In nearest-neighbour mode every track gets a
stable id, so the planner can still tell pedestrians apart across decisions. By id,
:meth:`VelocityEstimator.coasted` predicts the tracks missed in a cloud. (An alpha-beta filter measured no better
than finite differences on validation cases: docs/results.md, issue 39.)
"""
from __future__ import annotations

import numpy as np

GATE_MARGIN_M = 0.1  # association slack on top of max_speed * dt (detector noise)
MAX_SPEED = 2.0  # m/s: the policy node's max_human_speed default (fastest plausible pedestrian)
FORGET_S = 1.0  # s: the policy node's observation_timeout default (a track unseen longer is forgotten)


class VelocityEstimator:
    """Finite-difference velocities per pedestrian from consecutive position clouds."""

    def __init__(self, max_speed: float = 2.0, forget_s: float = 1.0):
        self.max_speed, self.forget_s = float(max_speed), float(forget_s)
        self.reset()

    def reset(self) -> None:
        self.tracks: dict[int, tuple[float, np.ndarray, np.ndarray]] = {}  # id -> (time s, position, velocity)
        self.prev: tuple[float, np.ndarray, np.ndarray] | None = None  # NN mode: (t, xy (N, 2), track ids)
        self.next_id = 1 << 20  # synthetic ids of nearest-neighbour tracks (far from typical detector ids)

    def update(self, t: float, xy: np.ndarray, ids: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Velocities (N, 2) of the detections ``xy`` (N, 2) at time ``t`` [s], and their ids (N,)."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        return self._by_id(t, xy, np.asarray(ids, dtype=np.int64)) if ids is not None else self._by_nn(t, xy)

    def _by_id(self, t: float, xy: np.ndarray, ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        vel = np.zeros_like(xy)
        for k, (i, p) in enumerate(zip(ids.tolist(), xy)):
            old = self.tracks.get(i)
            if old is not None:
                dt = t - old[0]
                if dt <= 0.0:  # the same (or an older) stamp again: keep the estimate
                    vel[k] = old[2]
                    continue
                if dt <= self.forget_s:
                    v = (p - old[1]) / dt
                    if np.hypot(*v) <= self.max_speed + GATE_MARGIN_M / dt:  # else: a new pedestrian, v = 0
                        vel[k] = v
            self.tracks[i] = (t, p.copy(), vel[k].copy())
        self.tracks = {i: tp for i, tp in self.tracks.items() if t - tp[0] <= self.forget_s}
        return vel, ids

    def coasted(self, t: float, seen: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The id tracks that are not in ``seen`` (ids of this cloud) and were seen within
        ``forget_s`` before ``t``: their positions (K, 2) predicted at constant velocity, velocities (K, 2) and
        ids (K,), as a tracker reports a person a detector missed for a frame or two."""
        seen = set(np.asarray(seen, dtype=np.int64).tolist())
        out = [(i, tr) for i, tr in self.tracks.items() if i not in seen and 0.0 < t - tr[0] <= self.forget_s]
        if not out:
            return np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0, dtype=np.int64)
        xy = np.array([tr[1] + tr[2] * (t - tr[0]) for _, tr in out])
        return xy, np.array([tr[2] for _, tr in out]), np.array([i for i, _ in out], dtype=np.int64)

    def _by_nn(self, t: float, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        n = len(xy)
        vel = np.zeros_like(xy)
        ids = np.full(n, -1, dtype=np.int64)
        prev = self.prev
        if prev is not None and n and len(prev[1]):
            dt = t - prev[0]
            if 0.0 < dt <= self.forget_s:
                d = np.linalg.norm(xy[:, None, :] - prev[1][None, :, :], axis=2)
                gate = self.max_speed * dt + GATE_MARGIN_M
                used_new, used_old = np.zeros(n, bool), np.zeros(len(prev[1]), bool)
                for flat in np.argsort(d, axis=None):
                    a, b = divmod(int(flat), d.shape[1])
                    if d[a, b] > gate:
                        break
                    if used_new[a] or used_old[b]:
                        continue
                    used_new[a] = used_old[b] = True
                    vel[a] = (xy[a] - prev[1][b]) / dt
                    ids[a] = prev[2][b]
        for a in np.flatnonzero(ids < 0):
            ids[a] = self.next_id
            self.next_id += 1
        if prev is None or t > prev[0]:
            self.prev = (t, xy.copy(), ids.copy())
        return vel, ids
