"""Pedestrians' reaction to the robot's beep (paper Eq. 8-9, Fig. 3), vectorised with numpy.

Every function broadcasts over leading batch dimensions so that the simulator (one world)
and the planner's crowd predictor (many candidate actions) share the same code.
"""
from __future__ import annotations

import numpy as np


def gaussian_influence(d: np.ndarray, beep_range: float) -> np.ndarray:
    """Gamma of Eq. (8): N(d; 0, r_b) density inside r_b, 0 outside."""
    d = np.asarray(d, dtype=float)
    g = np.exp(-(d ** 2) / (2 * beep_range ** 2)) / (np.sqrt(2 * np.pi) * beep_range)
    return np.where(d < beep_range, g, 0.0)


def front_direction(velocity: np.ndarray, to_goal: np.ndarray) -> np.ndarray:
    """Unit 'front' of the robot: its velocity, or towards its goal when standing still."""
    velocity = np.asarray(velocity, dtype=float)
    to_goal = np.asarray(to_goal, dtype=float)
    speed = np.linalg.norm(velocity, axis=-1, keepdims=True)
    gnorm = np.linalg.norm(to_goal, axis=-1, keepdims=True)
    g_unit = np.divide(to_goal, gnorm, out=np.zeros_like(to_goal), where=gnorm > 1e-9)
    v_unit = np.divide(velocity, speed, out=np.zeros_like(velocity), where=speed > 1e-9)
    return np.where(speed > 1e-9, v_unit, g_unit)


def affected(human_pos: np.ndarray, robot_pos: np.ndarray, front: np.ndarray, beep_range: float,
             zone: str = "front") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Which humans a beep reaches (Fig. 3) and their escape unit vectors (Eq. 9).

    human_pos (..., N, 2); robot_pos and front (..., 2). Returns (mask (..., N), d (..., N),
    unit (..., N, 2)). Front zone = the half-disc of radius r_b ahead of ``front``.
    """
    rel = human_pos - robot_pos[..., None, :]
    d = np.linalg.norm(rel, axis=-1)
    unit = np.divide(rel, d[..., None], out=np.zeros_like(rel), where=d[..., None] > 1e-9)
    mask = d < beep_range
    if zone == "front":
        mask &= np.einsum("...nk,...k->...n", rel, front) > 0.0
    return mask, d, unit


def react(human_pos: np.ndarray, human_vel: np.ndarray, robot_pos: np.ndarray, front: np.ndarray,
          beep: np.ndarray | bool, beep_range: float, reaction: str, zone: str) -> tuple[np.ndarray, np.ndarray]:
    """Velocity of each human after a beep.

    ``gaussian`` (Eq. 9): v_i <- Gamma(p_i) (p_i - p)/d_i for affected humans.
    ``evac`` (authors' ERVO simulator): v_i <- v_i + (p_i - p)/d_i, not clipped.
    ``human_vel`` is what the human would do otherwise (preferred velocity in the simulator,
    current velocity in the constant-velocity predictor). Returns (velocity, mask).
    """
    mask, d, unit = affected(human_pos, robot_pos, front, beep_range, zone)
    mask &= np.asarray(beep, dtype=bool)[..., None]
    if reaction == "gaussian":
        new = gaussian_influence(d, beep_range)[..., None] * unit
    else:
        new = human_vel + unit
    return np.where(mask[..., None], new, human_vel), mask
