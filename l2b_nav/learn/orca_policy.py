"""ORCA robot (the imitation-learning demonstrator and the ``orca`` evaluation baseline)."""
from __future__ import annotations

import numpy as np
import pyrvo

from ..sim.config import EnvConfig
from .planner import Decision


class OrcaPolicy:
    """Robot driven by ORCA among the observed humans (humans assumed to keep their velocity)."""

    policy = "orca"

    def __init__(self, env_cfg: EnvConfig, safety_space: float = 0.15):
        self.env_cfg = env_cfg.replace(beep=False)
        self.safety_space = safety_space
        self.meta = {"policy": "orca", "safety_space": safety_space}

    def decide(self, robot_state: np.ndarray, humans: np.ndarray, t: float = 0.0, ids=None) -> Decision:
        """ORCA's velocity among ``humans`` (``ids``, a tracker's, are not needed: ORCA keeps no history)."""
        c = self.env_cfg
        px, py, vx, vy, rc, gx, gy, vpref = [float(x) for x in robot_state[:8]]
        sim = pyrvo.RVOSimulator(c.time_step, c.neighbor_dist, c.max_neighbors, c.time_horizon,
                                 c.time_horizon_obst, rc + c.rvo_radius_margin + self.safety_space, vpref)
        rid = sim.add_agent((px, py))
        sim.set_agent_velocity(rid, (vx, vy))
        to_goal = np.array([gx - px, gy - py])
        dist = float(np.hypot(*to_goal))
        pref = to_goal / dist * vpref if dist > vpref else to_goal
        sim.set_agent_pref_velocity(rid, (float(pref[0]), float(pref[1])))
        for h in np.asarray(humans, dtype=float).reshape(-1, 5):
            i = sim.add_agent((float(h[0]), float(h[1])))
            sim.set_agent_radius(i, float(h[4]) + c.rvo_radius_margin + self.safety_space)
            sim.set_agent_max_speed(i, c.human_v_pref)
            sim.set_agent_velocity(i, (float(h[2]), float(h[3])))
            sim.set_agent_pref_velocity(i, (float(h[2]), float(h[3])))
        sim.do_step()
        v = sim.get_agent_velocity(rid).to_tuple()
        return Decision(float(v[0]), float(v[1]), False, -1)
