"""Privileged lookahead (CrowdNav's ``query_env``): s' read from a copy of the true simulator.

For ablation only. A real robot cannot run this: it needs every pedestrian's goal and the
crowd model itself. Models trained or evaluated this way are labelled ``query_env``.
"""
from __future__ import annotations

import numpy as np

from .planner import Decision, Planner, bounded_value, epsilon_greedy, pad_humans


class QueryEnvPlanner:
    """Scores each action by stepping a clone of the world; same value network and reward."""

    query_env = True

    def __init__(self, planner: Planner):
        self.planner = planner
        self.env_cfg, self.actions = planner.env_cfg, planner.actions
        self.meta = {**planner.meta, "lookahead": "query_env (privileged, ablation)"}

    @property
    def policy(self) -> str:
        return self.planner.policy

    def scores_worlds(self, worlds) -> np.ndarray:
        robots, humans, rewards, terminal, times = [], [], [], [], []
        for w in worlds:
            for vx, vy, beep in self.actions:
                twin = w.clone()
                res = twin.step(vx, vy, beep > 0.5)
                robots.append(twin.robot_state())
                humans.append(twin.human_states())
                rewards.append(res.reward)
                times.append(twin.time)
                terminal.append(res.outcome in ("success", "collision"))
        h, m = pad_humans(humans)
        robots = np.stack(robots)
        v = self.planner.value(robots, h, m).numpy()
        if self.planner.value_bound:
            v = bounded_value(v, robots, np.array(times), self.env_cfg, self.planner.discount)
        q = np.array(rewards) + np.where(terminal, 0.0, self.planner.discount * v)
        return q.reshape(len(worlds), len(self.actions))

    def act_worlds(self, worlds, epsilon: float = 0.0, rng: np.random.Generator | None = None) -> np.ndarray:
        return epsilon_greedy(self.scores_worlds(worlds), epsilon, rng)

    def decide_world(self, world) -> Decision:
        k = int(self.act_worlds([world])[0])
        vx, vy, beep = self.actions[k]
        return Decision(float(vx), float(vy), bool(beep > 0.5), k)
