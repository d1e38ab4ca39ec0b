"""The L2B reward R = R_e + R_s (paper Eq. 5-7), vectorised; used by the env and the planner.

d_t is the *surface* distance between the robot and the closest pedestrian (centre distance
minus both radii), taken as the closest approach within the step, as CrowdNav measures
``dmin``: with it, "collision" is d_t < 0 (Sec. V-A: r_c + r_i >= d) and the discomfort
distance d_disc = 0.2 m is a gap between bodies, as in CrowdNav.
"""
from __future__ import annotations

import numpy as np

from .config import EnvConfig


def reward_env(d_t, reached, t, cfg: EnvConfig) -> np.ndarray:
    """R_e of Eq. (6): 1 - alpha t/t_lim at the goal, -0.25 on collision (checked first), else 0."""
    d_t = np.asarray(d_t, dtype=float)
    collided = d_t < 0.0
    goal = cfg.success_reward - cfg.alpha * np.asarray(t, dtype=float) / cfg.t_lim
    return np.where(collided, cfg.collision_penalty, np.where(np.asarray(reached, bool), goal, 0.0))


def _beep_offset(cfg: EnvConfig) -> float:
    """The beep term's d_t is between centres (as Eq. 8-9 measure the beep's reach): surface plus both radii."""
    return cfg.robot_radius + cfg.human_radius


def reward_social(d_t, beep, cfg: EnvConfig) -> np.ndarray:
    """R_s of Eq. (7): beta (d_t - r_b) if beeping at someone within r_b, else eta (d_t - d_disc)
    inside the discomfort distance, else 0; times the time step (as CrowdNav scales discomfort).
    The discomfort term's d_t is the surface distance, the beep term's the centre distance."""
    d_t = np.asarray(d_t, dtype=float)
    beep = np.asarray(beep, dtype=bool)
    d_b = d_t + _beep_offset(cfg)
    rs = np.where(beep & (d_b < cfg.beep_range), cfg.beta * (d_b - cfg.beep_range),
                  np.where(d_t < cfg.discomfort_dist, cfg.eta * (d_t - cfg.discomfort_dist), 0.0))
    return rs * cfg.time_step


def reward(d_t, reached, beep, t, cfg: EnvConfig) -> tuple[np.ndarray, np.ndarray]:
    """(R_e, R_s) of Eq. (5); the reward is their sum."""
    return reward_env(d_t, reached, t, cfg), reward_social(d_t, beep, cfg)


def reward_scalar(d_t: float, reached: bool, beep: bool, t: float, cfg: EnvConfig) -> tuple[float, float]:
    """:func:`reward` for one step with Python floats (the simulator's hot path); same values."""
    if d_t < 0.0:
        r_e = cfg.collision_penalty
    elif reached:
        r_e = cfg.success_reward - cfg.alpha * t / cfg.t_lim
    else:
        r_e = 0.0
    d_b = d_t + _beep_offset(cfg)
    if beep and d_b < cfg.beep_range:
        r_s = cfg.beta * (d_b - cfg.beep_range)
    elif d_t < cfg.discomfort_dist:
        r_s = cfg.eta * (d_t - cfg.discomfort_dist)
    else:
        r_s = 0.0
    return float(r_e), float(r_s * cfg.time_step)


def return_bound(d_goal, t, cfg: EnvConfig, discount: float, radius=None) -> np.ndarray:
    """Largest discounted return R = R_e + R_s (Eq. 5-7) can still give from a state at time t
    whose robot centre is d_goal from the goal.

    Every term but the goal reward is <= 0 (config checks beta, eta >= 0 and the collision
    penalty <= 0), the goal reward 1 - alpha t/t_lim (Eq. 6) falls with time, and arrival
    (centre within r_c of the goal) needs at least k = floor((d_goal - r_c) / (v_pref dt)) + 1
    steps, so the return is at most max(0, discount^(k-1) (1 - alpha (t + k dt) / t_lim)).
    ``radius`` is the robot radius r_c of each state (default: the config's).
    The planner's ``value_bound`` clips V(s') to this: V does not see time (Eq. 10), so near
    the goal late in an episode it overestimates what is left (docs/lab_log.md).
    """
    d_goal = np.asarray(d_goal, dtype=float)
    r_c = cfg.robot_radius if radius is None else np.asarray(radius, dtype=float)
    step = cfg.v_pref * cfg.time_step
    # -1e-9: where d_goal - r_c is a whole number of steps, rounding may let the robot arrive a step early
    k = np.maximum(np.floor((d_goal - r_c) / step - 1e-9), 0.0) + 1.0
    goal = cfg.success_reward - cfg.alpha * (np.asarray(t, dtype=float) + k * cfg.time_step) / cfg.t_lim
    return np.maximum(0.0, discount ** (k - 1.0) * goal)
