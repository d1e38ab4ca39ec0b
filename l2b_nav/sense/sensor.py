"""A people sensor on the robot: what it detects of the crowd each frame, and the tracks built on it (ROS-free).

Geometry, all from the robot's centre c and the pedestrians' true centres p_i (radius r_i) at the frame's time,
with d_i = |p_i - c| and bearing phi_i = atan2(p_i - c):

- range: pedestrian i is in range when d_i <= ``sensor_range`` (0 or inf: unlimited);
- field of view: when |wrap(phi_i - facing)| <= ``fov`` / 2 (360: all around); ``facing`` is the heading of a
  unicycle, and for a holonomic robot its direction of motion, or towards its goal while it stands still;
- occlusion (a 2D lidar at c): i is hidden when a nearer pedestrian j (d_j < d_i) covers i's centre bearing, i.e.
  |wrap(phi_i - phi_j)| <= asin(min(1, r_j / d_j)), the half-angle of j's disc seen from c. The ray to i's centre
  ends on j; a partly covered pedestrian whose centre ray is free stays seen. Every pedestrian occludes (also one
  outside the field of view or missed this frame);
- misses: a seen pedestrian is missed with probability ``miss_rate`` (one uniform per pedestrian per frame);
- noise: a detection is the true centre plus N(0, ``position_noise``^2) per axis (two normals per pedestrian per
  frame).

Misses and noise draw from two streams of their own, spawned from the case's seed (``Scenario.sense_seed``) and
drawn for every pedestrian every frame, so the crowd's layout and each other's draws do not depend on them.
The detections go through :class:`~l2b_nav.sense.tracking.VelocityEstimator`, the policy node's own tracker, with
track ids that persist while a pedestrian is unseen for at most its forget window (a new id after that); the
robot also gets the tracks the tracker coasts through a missed frame (``VelocityEstimator.coasted``). The robot
knows its sensor's noise: with ``position_noise`` > 0 the tracker filters the positions too, and every pedestrian
reaches the planner widened by the tracker's margin (``sense.tracking``).
"""
from __future__ import annotations

import math

import numpy as np

from .tracking import FORGET_S, MAX_SPEED, VelocityEstimator

#: spawn key of the sensing streams under a case's seed sequence (far from ``SeedSequence.spawn``'s 0, 1, ...)
SENSE_KEY = 0x5E45E
NOISE, MISSES = 0, 1


def sense_seed(rng: np.random.Generator) -> np.random.SeedSequence | None:
    """The sensing streams' root for a case generator (None: ``rng`` has no seed sequence); consumes nothing."""
    ss = getattr(rng.bit_generator, "seed_seq", None)
    if not isinstance(ss, np.random.SeedSequence):
        return None
    return np.random.SeedSequence(ss.entropy, spawn_key=(*ss.spawn_key, SENSE_KEY))


def facing(robot_state: np.ndarray, unicycle: bool) -> float:
    """The sensor's axis [rad]: a unicycle's heading; a holonomic robot's velocity, or towards the goal at rest."""
    px, py, vx, vy, _, gx, gy, _, theta = (float(x) for x in robot_state[:9])
    if unicycle:
        return theta
    if math.hypot(vx, vy) > 1e-9:
        return math.atan2(vy, vx)
    return math.atan2(gy - py, gx - px) if math.hypot(gx - px, gy - py) > 1e-9 else theta


def visible(centre: np.ndarray, axis: float, pos: np.ndarray, radii: np.ndarray, sensor_range: float, fov_deg: float,
            occlusion: bool) -> np.ndarray:
    """(N,) bool: the pedestrians at ``pos`` (N, 2) in range, in the field of view and not occluded (module doc)."""
    rel = np.asarray(pos, float).reshape(-1, 2) - np.asarray(centre, float)[:2]
    d = np.hypot(rel[:, 0], rel[:, 1])
    phi = np.arctan2(rel[:, 1], rel[:, 0])
    seen = np.ones(len(d), bool)
    if 0.0 < sensor_range < math.inf:
        seen &= d <= sensor_range
    if fov_deg < 360.0:
        seen &= np.abs(_wrap(phi - axis)) <= math.radians(fov_deg) / 2.0
    if occlusion and len(d) > 1:
        half = np.arcsin(np.minimum(1.0, np.asarray(radii, float) / np.maximum(d, 1e-12)))  # (N,) of occluder j
        covers = np.abs(_wrap(phi[:, None] - phi[None, :])) <= half[None, :]  # [i, j]: j's disc covers i's bearing
        nearer = d[None, :] < d[:, None]
        seen &= ~(covers & nearer).any(axis=1)
    return seen


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2.0 * np.pi) - np.pi


class Sensor:
    """One robot's people sensor and tracker over an episode (``EnvConfig`` sensing keys; module doc)."""

    def __init__(self, cfg, seed: np.random.SeedSequence | None, n: int):
        self.cfg = cfg
        root = seed if seed is not None else np.random.SeedSequence(0)
        self._noise = np.random.default_rng(np.random.SeedSequence(root.entropy, spawn_key=(*root.spawn_key, NOISE)))
        self._miss = np.random.default_rng(np.random.SeedSequence(root.entropy, spawn_key=(*root.spawn_key, MISSES)))
        self.tracker = VelocityEstimator(MAX_SPEED, FORGET_S, cfg.position_noise)  # the robot knows its sensor's sigma
        self.track_id = np.arange(n, dtype=np.int64)  # pedestrian i's current track id (its index at first sight)
        self.last_seen = np.full(n, -math.inf)  # time of i's last detection
        self.next_id = n
        self.radius_of: dict[int, float] = {}  # track id -> its pedestrian's radius

    def detect(self, t: float, robot_state: np.ndarray, pos: np.ndarray, radii: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """This frame's detections: (index of each detected pedestrian (M,), noisy positions (M, 2), track ids (M,))."""
        c = self.cfg
        n = len(pos)
        noise = self._noise.standard_normal((n, 2))  # drawn every frame for everyone: streams stay aligned
        miss = self._miss.random(n)
        seen = visible(robot_state[:2], facing(robot_state, c.unicycle), pos, radii, c.sensor_range, c.fov,
                       c.occlusion) & (miss >= c.miss_rate)
        idx = np.flatnonzero(seen)
        xy = pos[idx] + c.position_noise * noise[idx]
        last = self.last_seen[idx]
        lost = np.isfinite(last) & (t - last > self.tracker.forget_s)  # unseen too long: a new track
        if lost.any():
            fresh = idx[lost]
            self.track_id[fresh] = self.next_id + np.arange(len(fresh))
            self.next_id += len(fresh)
        self.last_seen[idx] = t
        return idx, xy, self.track_id[idx].copy()

    def observe(self, t: float, robot_state: np.ndarray, pos: np.ndarray, radii: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
        """What the planner gets: humans (M, 5) px, py, vx, vy, radius of the detections (positions and velocities
        from the tracker, radii widened by its margin), then the tracks it coasts (missed this frame, seen within
        its forget window: predicted at constant velocity), and their track ids (M,)."""
        idx, xy, ids = self.detect(t, robot_state, pos, radii)
        xy, vel, ids = self.tracker.update(t, xy, ids)
        cxy, cvel, cids = self.tracker.coasted(t, ids)  # tracks missed this frame, predicted (their last radius)
        r = np.asarray(radii, float)[idx]
        self.radius_of.update(zip(ids.tolist(), r.tolist()))
        radius = np.concatenate([r, [self.radius_of[i] for i in cids.tolist()]]) + self.tracker.margin
        humans = np.concatenate([np.concatenate([xy, cxy]), np.concatenate([vel, cvel]), radius[:, None]], axis=1)
        return humans, np.concatenate([ids, cids])
