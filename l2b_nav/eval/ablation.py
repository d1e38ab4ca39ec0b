"""Beep ablations for evaluation: does the beep itself change the outcome?

``never``: the trained policy's moves, its beeps suppressed. ``front``: the trained policy's
moves, with a beep whenever a pedestrian is inside the beep's reach (front half-disc of r_b).
"""
from __future__ import annotations

import numpy as np

from ..sim import beep as beep_model

OVERRIDES = ("never", "front")


class BeepOverride:
    """Wraps a planner; replaces its beep decision by a fixed rule."""

    def __init__(self, planner, rule: str):
        if rule not in OVERRIDES:
            raise ValueError(f"beep override {rule!r} is invalid: expected one of {list(OVERRIDES)}")
        self.planner, self.rule = planner, rule
        self.env_cfg = planner.env_cfg
        self.meta = {**planner.meta, "beep_override": rule}
        self.policy = getattr(planner, "policy", "l2b_sarl")

    @property
    def response_tracking(self) -> bool:
        return getattr(self.planner, "response_tracking", False)

    @property
    def compliance_prior(self):
        return getattr(self.planner, "compliance_prior", None)

    @compliance_prior.setter
    def compliance_prior(self, value) -> None:
        self.planner.compliance_prior = value

    @property
    def response_pooling(self):
        return getattr(self.planner, "response_pooling", None)

    def reset(self) -> None:
        if hasattr(self.planner, "reset"):
            self.planner.reset()

    def decide(self, robot_state, humans, t=0.0, ids=None, observe=True):
        d = self.planner.decide(robot_state, humans, t, ids, observe=observe, record=False)
        if self.rule == "never":
            d.beep = False
        else:
            cfg = self.env_cfg
            pos, vel, goal = robot_state[0:2], np.array([d.vx, d.vy]), robot_state[5:7]
            front = beep_model.front_direction(vel, goal - pos)
            mask, _, _ = beep_model.affected(np.asarray(humans)[:, :2], pos, front, cfg.beep_range, cfg.beep_zone)
            d.beep = bool(mask.any())
        self.planner.record(robot_state, humans, d.vx, d.vy, d.beep, ids)  # the beep actually sent
        return d
