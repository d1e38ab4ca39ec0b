"""Recorded episodes: the simulator must reproduce them bit for bit (robot and crowd, rewards, outcome, metrics).

The fixture ``test/data/sim_trajectories.json`` was written by this file's recorder from the simulator
before its speed-up (issue 37); rewrite it only for an intended change of the dynamics:

    PYTHONPATH=. python test/test_sim_trajectory_record.py

Each step is stored as a short digest of its exact float64 values (positions, velocities, rewards, distance,
observation), the final state and the episode's metrics as exact numbers.
"""
from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path

import numpy as np
import pytest

from l2b_nav.learn.vec import VecWorlds
from l2b_nav.sim.config import EnvConfig
from l2b_nav.sim.crowd_cost import crowd_delay
from l2b_nav.sim.env import CrowdNavEnv
from l2b_nav.sim.scenario import case_rng, circle_crossing
from l2b_nav.sim.world import World

FIXTURE = Path(__file__).parent / "data" / "sim_trajectories.json"
DIGITS = 8  # hex digits of each step's digest

#: (name, how it is driven, environment overrides, case, action seed)
EPISODES = [
    ("env_n5_evac", "env", {"num_humans": 5}, 0, 1),
    ("env_n20_steer_c05", "env", {"num_humans": 20, "reaction": "steer", "compliance": 0.5}, 1, 2),
    ("world_n10_evac_c05", "world", {"num_humans": 10, "compliance": 0.5}, 2, 3),
    ("world_n20_steer_visible", "world", {"num_humans": 20, "reaction": "steer", "robot_visible": True}, 3, 4),
    ("world_n15_gaussian_full", "world", {"num_humans": 15, "reaction": "gaussian", "beep_zone": "full"}, 4, 5),
    ("world_n20_evac_c05", "world", {"num_humans": 20, "compliance": 0.5}, 5, 6),
]
VEC_STEPS = 80


def digest(*values) -> str:
    """First DIGITS hex digits of the sha256 of the values as little-endian float64."""
    h = hashlib.sha256()
    for v in values:
        h.update(np.ascontiguousarray(np.asarray(v, dtype=float), dtype="<f8").tobytes())
    return h.hexdigest()[:DIGITS]


def exact(x):
    """Floats and arrays as JSON (inf and nan as strings: json floats round-trip exactly)."""
    if isinstance(x, np.ndarray):
        return [exact(v) for v in x.tolist()]
    if isinstance(x, list | tuple):
        return [exact(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return repr(x)
    return x


def make_world(cfg: EnvConfig, case: int) -> World:
    """Case ``case`` of the test stream with every per-step figure of the crowd's cost measured."""
    return World(cfg, circle_crossing(cfg, case_rng("test", case)), measure_crowd=True)


def make_env(cfg: EnvConfig) -> CrowdNavEnv:
    return CrowdNavEnv(cfg)


def policy(w: World, rng: np.random.Generator) -> int:
    """A 17-set action: the move with the most progress to the goal among those keeping 0.2 m from everyone's
    next position (the clearest move if none does), beeping at someone within 1.2 m; sometimes a random one."""
    if rng.random() < 0.2:
        return int(rng.integers(17))
    angles = np.arange(8) * np.pi / 4
    moves = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    robot = w.robot_pos + moves * w.cfg.time_step
    humans = w.human_pos + w.human_vel * w.cfg.time_step
    gap = np.linalg.norm(robot[:, None] - humans[None], axis=-1).min(axis=1, initial=np.inf) - 0.6
    progress = -np.linalg.norm(robot - w.robot_goal, axis=1)
    k = int(np.argmax(np.where(gap > 0.2, progress, -1e9 + gap)))
    near = w.crowd.n and np.linalg.norm(w.human_pos - w.robot_pos, axis=1).min() < 1.2
    return k + 8 if near else k


def command(w: World, rng: np.random.Generator) -> tuple[float, float, bool]:
    """:func:`policy`'s move as a raw command scaled by a random factor in [0.5, 1.5] (beyond 1: clipped)."""
    a = policy(w, rng)
    if a == 16:
        return 0.0, 0.0, False
    speed = rng.uniform(0.5, 1.5)
    return speed * math.cos(a % 8 * math.pi / 4), speed * math.sin(a % 8 * math.pi / 4), a >= 8


def step_digest(w: World, res) -> str:
    return digest(w.robot_pos, w.robot_vel, w.human_pos, w.human_vel,
                  [res.reward, res.r_e, res.r_s, res.d_t, res.beep, res.reacted])


def final_state(w: World) -> dict:
    m = w.metrics
    return {"robot_pos": exact(w.robot_pos), "human_pos": exact(w.human_pos),
            "outcome": m.outcome, "steps": m.steps, "time": m.time, "ret": m.ret, "beeps": m.beeps,
            "discomfort_steps": m.discomfort_steps, "min_separation": exact(m.min_separation),
            "path_length": m.path_length, "reactions": m.reactions}


def crowd_cost_state(w: World, overlaps: list[int]) -> dict:
    return {"overlaps": overlaps, "human_overlaps": w.metrics.human_overlaps,
            "human_arrival": exact(w.human_arrival), "crowd_delay": crowd_delay(w)}


def record_env(overrides: dict, case: int, seed: int) -> dict:
    """An episode through CrowdNavEnv.step: the world's step and the observation of every step."""
    env = make_env(EnvConfig(**overrides))
    obs, _ = env.reset(options={"stream": "test", "case": case})
    rng = np.random.default_rng(seed)
    steps = [digest(obs["robot"], obs["humans"], obs["closest"])]
    done = False
    while not done:
        obs, r, terminated, truncated, info = env.step(policy(env.world, rng))
        steps.append(digest(obs["robot"], obs["humans"], obs["closest"], env.world.human_vel,
                            [r, info["r_e"], info["r_s"], info["d_t"], info["beep"], info["reacted"]]))
        done = terminated or truncated
    return {"steps": steps, "final": final_state(env.world)}


def record_world(overrides: dict, case: int, seed: int) -> dict:
    """An episode through World.step with raw commands (some beyond v_pref, so clipped) and the crowd's cost."""
    w = make_world(EnvConfig(**overrides), case)
    rng = np.random.default_rng(seed)
    steps, overlaps = [], []
    while not w.done:
        res = w.step(*command(w, rng))
        steps.append(step_digest(w, res))
        overlaps.append(res.human_overlaps)
    return {"steps": steps, "final": final_state(w), "crowd_cost": crowd_cost_state(w, overlaps)}


def record_vec() -> dict:
    """Three batched training worlds of mixed density restarting on new cases, VEC_STEPS steps."""
    densities = iter([5, 20, 10] * 40)
    vec = VecWorlds(EnvConfig(compliance=0.5), 3, "train", iter(range(100)), lambda: next(densities), 20)
    rng = np.random.default_rng(7)
    steps, ends = [], []
    for _ in range(VEC_STEPS):
        idx = vec.active
        commands = np.array([[rng.uniform(-1, 1), rng.uniform(-0.5, 1.5), rng.random() < 0.5] for _ in idx])
        results, finished = vec.step(idx, commands)
        robot, humans, mask, t = vec.observe(idx)
        steps.append(digest(robot, humans, mask, t, [[r.reward, r.d_t, r.reacted] for r in results]))
        ends += [[k, n, m.outcome, m.steps, m.ret] for k, n, m in finished]
        vec.restart_finished(idx)
    return {"steps": steps, "ends": ends}


def record() -> dict:
    out = {}
    for name, how, overrides, case, seed in EPISODES:
        out[name] = (record_env if how == "env" else record_world)(overrides, case, seed)
    out["vec"] = record_vec()
    return out


def first_difference(got: list, want: list) -> str:
    k = next((i for i, (a, b) in enumerate(zip(got, want)) if a != b), min(len(got), len(want)))
    return f"first differing step {k} of {len(want)} recorded ({len(got)} now)"


@pytest.fixture(scope="module")
def recorded() -> dict:
    return json.loads(FIXTURE.read_text())


@pytest.mark.parametrize("name, how, overrides, case, seed", EPISODES, ids=[e[0] for e in EPISODES])
def test_episode_is_reproduced_bit_for_bit(recorded, name, how, overrides, case, seed):
    got = json.loads(json.dumps((record_env if how == "env" else record_world)(overrides, case, seed)))
    want = recorded[name]
    assert got["steps"] == want["steps"], first_difference(got["steps"], want["steps"])
    assert got["final"] == want["final"]
    assert got.get("crowd_cost") == want.get("crowd_cost")


def test_batched_worlds_are_reproduced_bit_for_bit(recorded):
    got = json.loads(json.dumps(record_vec()))
    assert got["steps"] == recorded["vec"]["steps"], first_difference(got["steps"], recorded["vec"]["steps"])
    assert got["ends"] == recorded["vec"]["ends"]


if __name__ == "__main__":
    FIXTURE.parent.mkdir(exist_ok=True)
    FIXTURE.write_text(json.dumps(record(), separators=(",", ":")) + "\n")
    print(f"wrote {FIXTURE} ({FIXTURE.stat().st_size} bytes)")
