"""Gymnasium environment ``l2b_nav/CrowdNav-v0``: the paper's circle-crossing task with beeps."""
from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from .actions import action_table
from .config import EnvConfig
from .scenario import case_rng, circle_crossing
from .world import World

ROBOT_FIELDS = ("px", "py", "vx", "vy", "radius", "gx", "gy", "v_pref", "theta", "r_b")
HUMAN_FIELDS = ("px", "py", "vx", "vy", "radius")


class CrowdNavEnv(gym.Env):
    """Robot crossing a circle of ORCA pedestrians; actions are design doc §3.3 indices.

    Observation (Dict): ``robot`` (10: px, py, vx, vy, radius, gx, gy, v_pref, theta, r_b),
    ``humans`` (N x 5: px, py, vx, vy, radius) and ``closest`` (5, the crowd-agent state of
    Eq. 11). ``options={"stream": "test", "case": k}`` in ``reset`` replays a fixed case. With a limited sensor
    (``sensor_range``, ``fov``, ``occlusion``, ``position_noise``, ``miss_rate``: ``sense.sensor``) ``humans`` holds
    the detections with tracked velocities in its first rows, ``observed`` (N, 1 = a detection) says which.
    Use :meth:`step_command` for a raw (u0, u1, beep) command (``World.step``: (vx, vy) holonomic, (v, omega)
    unicycle; ``kinematics=unicycle`` gives the unicycle action set of ``sim.actions`` and a heading in theta).
    ``measure_crowd``: the worlds also
    measure the crowd's cost every step (``info["human_overlaps"]``, else None; see ``World``).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}

    def __init__(self, config: EnvConfig | None = None, render_mode: str | None = None, *,
                 measure_crowd: bool = False, **kwargs: Any):
        cfg = config if config is not None else EnvConfig()
        self.cfg = cfg.replace(**kwargs) if kwargs else cfg
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode={render_mode!r} is invalid: expected one of "
                             f"{self.metadata['render_modes']} or None")
        self.render_mode = render_mode
        self.measure_crowd = measure_crowd
        self.actions = action_table(self.cfg.beep, self.cfg.v_pref, self.cfg.kinematics, self.cfg.omega_max)
        self._commands = [(float(vx), float(vy), bool(b)) for vx, vy, b in self.actions]  # as Python scalars
        self.action_space = spaces.Discrete(len(self.actions))
        n = self.cfg.num_humans
        big = np.float32(1e3)
        self.observation_space = spaces.Dict({
            "robot": spaces.Box(-big, big, (len(ROBOT_FIELDS),), np.float32),
            "humans": spaces.Box(-big, big, (n, len(HUMAN_FIELDS)), np.float32),
            "closest": spaces.Box(-big, big, (len(HUMAN_FIELDS),), np.float32),
        })
        if not self.cfg.ideal_sensor:  # rows 0..M-1 of humans are the M detections (sense.sensor), 1 in observed
            self.observation_space["observed"] = spaces.Box(0, 1, (n,), np.int8)
        self.world: World | None = None

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        options = options or {}
        if "case" in options:
            rng = case_rng(options.get("stream", "test"), int(options["case"]))
        else:
            rng = self.np_random
        self.world = World(self.cfg, circle_crossing(self.cfg, rng), record=self.render_mode is not None,
                           measure_crowd=self.measure_crowd)
        return self._obs(), {}

    def step(self, action):
        # fast path for a plain int; anything else goes through the action space's own check
        if not (type(action) is int and 0 <= action < len(self._commands)) and not self.action_space.contains(action):
            raise ValueError(f"action={action!r} is invalid: expected an integer in [0, {self.action_space.n - 1}]")
        return self.step_command(*self._commands[int(action)])

    def step_command(self, u0: float, u1: float, beep: bool = False):
        """Raw command and beep flag: holonomic, map-frame velocity (vx, vy) in m/s (clipped to v_pref); unicycle,
        (v m/s, omega rad/s) clipped to the limits (``sim.kinematics``)."""
        if self.world is None:
            raise RuntimeError("call reset() before step()")
        if not (math.isfinite(u0) and math.isfinite(u1)):
            names = ("v", "omega") if self.cfg.unicycle else ("vx", "vy")
            raise ValueError(f"command ({names[0]}={u0}, {names[1]}={u1}) is not finite; expected finite numbers")
        res = self.world.step(u0, u1, beep)
        terminated = res.outcome in ("success", "collision")
        truncated = res.outcome == "timeout"
        info = {"r_e": res.r_e, "r_s": res.r_s, "d_t": res.d_t, "beep": res.beep, "reacted": res.reacted,
                "human_overlaps": res.human_overlaps, "outcome": res.outcome, "time": self.world.time}
        if res.outcome is not None:
            info["episode_metrics"] = self.world.metrics
        return self._obs(), float(res.reward), terminated, truncated, info

    def _obs(self) -> dict:
        w = self.world
        if w.sensor is not None:
            return self._sensed_obs()
        humans = w.human_states().astype(np.float32).reshape(self.cfg.num_humans, 5)
        i = w.closest_index()
        return {"robot": w.robot_state().astype(np.float32),
                "humans": humans,
                "closest": humans[i].copy() if i >= 0 else np.zeros(5, np.float32)}

    def _sensed_obs(self) -> dict:
        """The observation of a limited sensor (``World.observe``): the M detections first, zero rows after."""
        w, n = self.world, self.cfg.num_humans
        seen, _ = w.observe()
        m = len(seen)
        humans = np.zeros((n, 5), np.float32)
        humans[:m] = seen
        observed = np.zeros(n, np.int8)
        observed[:m] = 1
        closest = np.zeros(5, np.float32)
        if m:
            rel = seen[:, :2] - w.robot_pos
            closest = humans[int(np.argmin(np.hypot(rel[:, 0], rel[:, 1]) - seen[:, 4]))].copy()
        return {"robot": w.robot_state().astype(np.float32), "humans": humans, "closest": closest,
                "observed": observed}

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without render_mode; pass render_mode='rgb_array'")
            return None
        from .render import render_rgb
        return render_rgb(self.world)
