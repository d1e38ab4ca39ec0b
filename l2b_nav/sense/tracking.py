"""Tracks of pedestrians from a detector that reports positions only (ROS-free: the policy node and the simulated
sensor of ``sense.sensor`` share it).

A leg or person detector publishes x, y (perhaps an id) per pedestrian and no velocity. The planner needs
velocities, so :class:`VelocityEstimator` tracks consecutive clouds: by id when the cloud has ids, else by
nearest neighbour (greedy, closest pairs first, each live track predicted to the cloud at constant velocity and
matched within the distance a pedestrian can walk at ``max_speed`` since its last detection; every track gets a
stable id). A pedestrian seen for the first time (or after more
than ``forget_s`` unseen) gets velocity 0. :meth:`VelocityEstimator.coasted` predicts the tracks missed in a
cloud.

How a track follows its detections depends on the detector's position noise sigma (``position_noise``, m per
axis):

- sigma = 0 (exact detections): finite differences of consecutive positions, the positions as detected;
- sigma > 0: a constant-velocity Kalman filter per track and axis (state x, v; white acceleration of
  ``ACCEL_NOISE`` m/s^2; measurement variance sigma^2), which smooths the positions as well as the velocities.
  The planner also widens every pedestrian by ``margin`` = ``MARGIN_SIGMAS`` sigma, so that it keeps clear of
  where the pedestrian may be. A pedestrian predicted forward to a later decision (the policy node's ``rate``
  trigger, ``learn.robot_loop``) is widened by :func:`prediction_margin` as well, for any sigma.

Chosen on validation cases 0-199 (docs/results.md, "What a robot sees, and when"): at sigma = 0.05 m finite
differences lost 0.12 and 0.23 success at N = 15 and 20 against the ideal sensor, the filter with the margin nothing
measurable.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

GATE_MARGIN_M = 0.1  # association slack on top of max_speed * dt (detector noise)
MAX_SPEED = 2.0  # m/s: the policy node's max_human_speed default (fastest plausible pedestrian)
FORGET_S = 1.0  # s: the policy node's observation_timeout default (a track unseen longer is forgotten)
ACCEL_NOISE = 1.0  # m/s^2: the Kalman filter's white acceleration (validation: 0.5 and 2 measured no better)
MARGIN_SIGMAS = 3.0  # the planner's margin around a noisy pedestrian, in sigmas (validation: 2 and 4 were worse)
START_SPEED_VAR = 1.0  # (m/s)^2: a new track's velocity variance (it starts at 0, pedestrians walk ~1 m/s)


def prediction_margin(age: float) -> float:
    """How much wider [m] the planner should see a pedestrian predicted ``age`` seconds ahead at constant velocity:
    ``MARGIN_SIGMAS`` times the position error that the filter's white acceleration gives, ACCEL_NOISE age^2 / 2."""
    return MARGIN_SIGMAS * ACCEL_NOISE * max(0.0, float(age)) ** 2 / 2.0


class Track(NamedTuple):
    """One pedestrian's track: time of its last detection [s], position (2,), velocity (2,), and its Kalman
    covariance (2, 2) of (x, v) per axis (None for finite differences)."""
    t: float
    pos: np.ndarray
    vel: np.ndarray
    cov: np.ndarray | None

    def at(self, t: float) -> np.ndarray:
        """The position (2,) predicted at ``t`` at constant velocity."""
        return self.pos + self.vel * (t - self.t)


class VelocityEstimator:
    """Velocities (and, for noisy detections, smoothed positions) per pedestrian from consecutive clouds."""

    def __init__(self, max_speed: float = MAX_SPEED, forget_s: float = FORGET_S, position_noise: float = 0.0):
        self.max_speed, self.forget_s = float(max_speed), float(forget_s)
        self.reset()
        self.set_noise(position_noise)

    @property
    def margin(self) -> float:
        """How much wider [m] the planner should see every pedestrian: ``MARGIN_SIGMAS`` sigma (0 when exact)."""
        return MARGIN_SIGMAS * self.position_noise

    def reset(self) -> None:
        self.tracks: dict[int, Track] = {}
        self.next_id = 1 << 20  # synthetic ids of nearest-neighbour tracks (far from typical detector ids)

    def set_noise(self, position_noise: float) -> None:
        """Another detector sigma from now on: the tracks (and the ids to come) are kept, each with a new track's
        covariance (the policy node's ``detection_noise`` set at run time)."""
        if not (np.isfinite(position_noise) and position_noise >= 0.0):
            raise ValueError(f"position_noise={position_noise!r}: expected a standard deviation >= 0 m")
        self.position_noise = float(position_noise)
        self.tracks = {i: tr._replace(cov=self._start_cov()) for i, tr in self.tracks.items()}

    def update(self, t: float, xy: np.ndarray, ids: np.ndarray | None = None
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The detections ``xy`` (N, 2) at time ``t`` [s] tracked: positions (N, 2) (smoothed when noisy, else
        ``xy``), velocities (N, 2) and track ids (N,)."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        if ids is not None:
            ids, matched = np.asarray(ids, dtype=np.int64), np.zeros(len(xy), bool)
        else:
            ids, matched = self._associate(t, xy)
        pos, vel = xy.copy(), np.zeros_like(xy)
        for k, (i, z) in enumerate(zip(ids.tolist(), xy)):
            old = self.tracks.get(i)
            if old is not None and t - old.t <= 0.0:  # the same (or an older) stamp again: keep the estimate
                vel[k] = old.vel
                if old.cov is not None:
                    pos[k] = old.pos
                continue
            live = old is not None and t - old.t <= self.forget_s
            track = self._follow(old, t, z, gate=not matched[k]) if live else None
            if track is None:  # first sight, forgotten, or not plausibly the same pedestrian: standing
                track = Track(t, z.copy(), np.zeros(2), self._start_cov())
            pos[k], vel[k] = track.pos, track.vel
            self.tracks[i] = track
        self.tracks = {i: tr for i, tr in self.tracks.items() if t - tr.t <= self.forget_s}
        return pos, vel, ids

    def _start_cov(self) -> np.ndarray | None:
        return None if self.position_noise == 0.0 else np.diag([self.position_noise ** 2, START_SPEED_VAR])

    def _follow(self, old: Track, t: float, z: np.ndarray, gate: bool = True) -> Track | None:
        """``old`` moved on to detection ``z`` at ``t`` (None: ``z`` is too far to be the same pedestrian; ``gate``
        False: the association already judged it)."""
        dt = t - old.t
        if old.cov is None:  # exact detections: finite differences
            v = (z - old.pos) / dt
            ok = not gate or np.hypot(*v) <= self.max_speed + GATE_MARGIN_M / dt
            return Track(t, z.copy(), v, None) if ok else None
        f = np.array([[1.0, dt], [0.0, 1.0]])
        q = ACCEL_NOISE ** 2 * np.array([[dt ** 4 / 4.0, dt ** 3 / 2.0], [dt ** 3 / 2.0, dt ** 2]])
        x = f @ np.stack([old.pos, old.vel])  # (x, v) rows, one column per axis
        p = f @ old.cov @ f.T + q
        innovation = z - x[0]
        if gate and np.hypot(*innovation) > self.max_speed * dt + GATE_MARGIN_M + self.margin:
            return None
        gain = p[:, 0] / (p[0, 0] + self.position_noise ** 2)
        x = x + gain[:, None] * innovation[None, :]
        return Track(t, x[0], x[1], p - np.outer(gain, p[0]))

    def coasted(self, t: float, seen: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The tracks that are not in ``seen`` (ids of this cloud) and were seen within ``forget_s`` before
        ``t``: their positions (K, 2) predicted at constant velocity, velocities (K, 2) and ids (K,), as a tracker
        reports a person a detector missed for a frame or two."""
        seen = set(np.asarray(seen, dtype=np.int64).tolist())
        out = [(i, tr) for i, tr in self.tracks.items() if i not in seen and 0.0 < t - tr.t <= self.forget_s]
        if not out:
            return np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0, dtype=np.int64)
        xy = np.array([tr.at(t) for _, tr in out])
        return xy, np.array([tr.vel for _, tr in out]), np.array([i for i, _ in out], dtype=np.int64)

    def _associate(self, t: float, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Track ids of a cloud without ids, and which detections were matched to a track: each detection takes the
        nearest unused live track (seen within ``forget_s`` before ``t``, predicted to ``t`` at constant velocity)
        within a walk at ``max_speed`` of the prediction (closest pairs first), else a new id. A pedestrian missed
        for a frame so keeps its id, as with a detector's ids."""
        n = len(xy)
        ids, matched = np.full(n, -1, dtype=np.int64), np.zeros(n, bool)
        live = [(i, tr) for i, tr in self.tracks.items() if 0.0 < t - tr.t <= self.forget_s]
        if n and live:
            dt = np.array([t - tr.t for _, tr in live])
            pred = np.array([tr.at(t) for _, tr in live])
            d = np.linalg.norm(xy[:, None, :] - pred[None, :, :], axis=2)
            gate = self.max_speed * dt + GATE_MARGIN_M + self.margin  # (K,) per track
            used_old = np.zeros(len(live), bool)
            for flat in np.argsort(d, axis=None, kind="stable"):
                a, b = divmod(int(flat), d.shape[1])
                if matched[a] or used_old[b] or d[a, b] > gate[b]:
                    continue
                matched[a] = used_old[b] = True
                ids[a] = live[b][0]
        for a in np.flatnonzero(ids < 0):
            ids[a] = self.next_id
            self.next_id += 1
        return ids, matched
