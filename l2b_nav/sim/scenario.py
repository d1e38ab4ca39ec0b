"""Circle-crossing scenarios (paper Sec. V-A, CrowdNav's generator) from disjoint seed streams."""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from ..sense.sensor import sense_seed
from .config import EnvConfig

#: Seed streams never overlap: the stream id is part of the seed entropy.
STREAMS = {"test": 0, "val": 1, "train": 2}
ROBOT_START = (0.0, -4.0)
ROBOT_GOAL = (0.0, 4.0)


@dataclass(frozen=True)
class Scenario:
    robot_start: np.ndarray  # (2,)
    robot_goal: np.ndarray  # (2,)
    human_starts: np.ndarray  # (N, 2)
    human_goals: np.ndarray  # (N, 2)
    human_radii: np.ndarray  # (N,)
    #: (N,) uniforms in [0, 1) from their own stream: pedestrian i reacts to beeps iff u_i < compliance
    #: (None: every pedestrian does for any compliance > 0, e.g. in hand-made test scenes)
    compliance_u: np.ndarray | None = None
    #: root of the case's sensing streams (``sense.sensor``; None: seed 0, e.g. in hand-made test scenes)
    sense_seed: np.random.SeedSequence | None = None


def compliance_draws(rng: np.random.Generator, n: int) -> np.ndarray:
    """The responsiveness uniforms of a case: drawn from a child of ``rng``'s seed sequence, so they
    neither consume nor depend on the layout's stream, and they are nested over compliance levels
    (the responsive set at compliance 0.5 is a subset of the one at 0.8)."""
    seed_seq = getattr(rng.bit_generator, "seed_seq", None)
    if seed_seq is None:  # a generator without a seed sequence: derive one from its state
        seed_seq = np.random.SeedSequence(int(rng.bit_generator.random_raw()))
    return np.random.default_rng(seed_seq.spawn(1)[0]).random(n)


def case_rng(stream: str, index: int) -> np.random.Generator:
    """Random generator of case ``index`` of a seed stream ("test", "val" or "train")."""
    if stream not in STREAMS:
        raise ValueError(f"stream={stream!r} is invalid: expected one of {sorted(STREAMS)}")
    if int(index) < 0:
        raise ValueError(f"case index={index} is invalid: expected an integer >= 0")
    return np.random.default_rng([0x12B, STREAMS[stream], int(index)])


def circle_crossing(cfg: EnvConfig, rng: np.random.Generator, max_tries: int = 1000,
                    max_restarts: int = 100) -> Scenario:
    """Humans on a circle with uniform noise, goals opposite; rejection as in CrowdNav.

    Each pedestrian's responsiveness uniform (:func:`compliance_draws`) comes from a separate
    stream, so a case keeps its layout for every ``compliance``; so do the sensing streams (``sense_seed``).
    A human is redrawn while it is closer than r_i + r_j + d_disc to any placed agent's start
    or goal. Random sequential placement can jam (about 1 in 4 layouts at N = 20 on the 4 m
    circle), so a jammed layout is restarted from scratch with the same generator: the result
    stays a deterministic function of the seed.
    """
    u = compliance_draws(rng, cfg.num_humans)
    for _ in range(max_restarts):
        scenario = _place(cfg, rng, max_tries)
        if scenario is not None:
            return dataclasses.replace(scenario, compliance_u=u, sense_seed=sense_seed(rng))
    raise RuntimeError(f"could not place num_humans={cfg.num_humans} on a circle of radius "
                       f"{cfg.circle_radius} m; use fewer humans or a larger circle_radius")


def _place(cfg: EnvConfig, rng: np.random.Generator, max_tries: int) -> Scenario | None:
    r = cfg.circle_radius
    start = np.array(ROBOT_START) * r / 4.0
    goal = np.array(ROBOT_GOAL) * r / 4.0
    n = cfg.num_humans
    pts = np.empty((2 * n + 2, 2))  # starts and goals of everyone placed so far
    radii = np.empty(2 * n + 2)
    pts[0], pts[1] = start, goal
    radii[:2] = cfg.robot_radius
    k = 2
    batch = 32  # candidates per try batch: 32 angles, then 32 (x, y) noise pairs; the first valid one is taken
    n_batches = len(range(0, max_tries, batch))
    bits = rng.bit_generator
    for _ in range(n):
        min_d2 = (radii[:k] + cfg.human_radius + cfg.discomfort_dist) ** 2
        p = None
        done, chunk = 0, 1
        while done < n_batches:
            # Several batches are drawn and checked at once (one draw of m * 96 numbers is the same stream
            # as m draws of 32 + 64). If a batch before the last one succeeds, the generator is rewound and
            # advanced by exactly the batches used, so the stream and the scenario are those of one batch
            # at a time.
            m = min(chunk, n_batches - done)
            state = bits.state if m > 1 else None
            u = rng.random((m, 3 * batch))
            angle = u[:, :batch] * 2 * np.pi
            noise_x = (u[:, batch::2] - 0.5) * cfg.start_noise * cfg.human_v_pref  # noise pairs (x, y) follow
            noise_y = (u[:, batch + 1::2] - 0.5) * cfg.start_noise * cfg.human_v_pref
            cx = (r * np.cos(angle) + noise_x).ravel()
            cy = (r * np.sin(angle) + noise_y).ravel()
            dx = cx[:, None] - pts[:k, 0]
            dy = cy[:, None] - pts[:k, 1]
            ok = (dx * dx + dy * dy >= min_d2).all(axis=1)
            if ok.any():
                j = int(np.argmax(ok))
                used = j // batch + 1
                if used < m:
                    bits.state = state
                    rng.random(used * 3 * batch)
                p = np.array([cx[j], cy[j]])
                break
            done += m
            chunk *= 4
        if p is None:
            return None
        pts[k], pts[k + 1] = p, -p
        radii[k:k + 2] = cfg.human_radius
        k += 2
    starts = pts[2:k:2].reshape(n, 2)
    return Scenario(start, goal, starts.copy(), -starts, np.full(n, cfg.human_radius))
