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


def unit_or_zero(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(v / |v| or 0 where |v| <= 1e-9, |v| > 1e-9) for vectors (..., 2), the latter with a kept last axis."""
    v = np.asarray(v, dtype=float)
    norm = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.divide(v, norm, out=np.zeros_like(v), where=norm > 1e-9), norm > 1e-9


def front_direction(velocity: np.ndarray, to_goal: np.ndarray) -> np.ndarray:
    """Unit 'front' of the robot: its velocity, or towards its goal when standing still."""
    v_unit, moving = unit_or_zero(velocity)
    return np.where(moving, v_unit, unit_or_zero(to_goal)[0])


def capped(v: np.ndarray, max_speed: float) -> np.ndarray:
    """Velocities (..., 2) scaled down to at most ``max_speed``."""
    speed = np.linalg.norm(v, axis=-1, keepdims=True)
    return v * np.minimum(1.0, max_speed / np.maximum(speed, 1e-12))


def affected(human_pos: np.ndarray, robot_pos: np.ndarray, front: np.ndarray, beep_range: float,
             zone: str = "front") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Which humans a beep reaches (Fig. 3) and their escape unit vectors (Eq. 9).

    human_pos (..., N, 2); robot_pos and front (..., 2), broadcasting (the planner passes one position
    and many fronts). Returns (mask (..., N), d (..., N),
    unit (..., N, 2)). Front zone = the half-disc of radius r_b ahead of ``front``.
    """
    rel = human_pos - robot_pos[..., None, :]
    d = np.linalg.norm(rel, axis=-1)
    unit = np.divide(rel, d[..., None], out=np.zeros_like(rel), where=d[..., None] > 1e-9)
    mask = d < beep_range
    if zone == "front":  # (not in place: ``front`` may carry more leading dimensions than the positions)
        mask = mask & (np.einsum("...nk,...k->...n", rel, front) > 0.0)
    return mask, d, unit


def react(human_pos: np.ndarray, human_vel: np.ndarray, robot_pos: np.ndarray, front: np.ndarray,
          beep: np.ndarray | bool, beep_range: float, reaction: str, zone: str, escape_speed: float = 1.5,
          gain: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Velocity of each human after a beep, and which humans it reached: :func:`reached` then :func:`respond`.

    ``human_vel`` is what the human would do otherwise (preferred velocity in the simulator,
    current velocity in the constant-velocity predictor). Returns (velocity, mask).
    """
    mask, d, unit = reached(human_pos, robot_pos, front, beep, beep_range, zone)
    return respond(human_vel, mask, d, unit, beep_range, reaction, escape_speed, gain), mask


def reached(human_pos: np.ndarray, robot_pos: np.ndarray, front: np.ndarray, beep: np.ndarray | bool,
            beep_range: float, zone: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(mask, d, unit) of :func:`affected`, the mask cleared where ``beep`` (...) is False: the geometry of a
    beep, which depends on no pedestrian's response (the planner computes it once for every gain it tries)."""
    mask, d, unit = affected(human_pos, robot_pos, front, beep_range, zone)
    return mask & np.asarray(beep, dtype=bool)[..., None], d, unit


def respond(human_vel: np.ndarray, mask: np.ndarray, d: np.ndarray, unit: np.ndarray, beep_range: float,
            reaction: str, escape_speed: float = 1.5, gain: np.ndarray | None = None) -> np.ndarray:
    """Velocity of each human given the beep's geometry (:func:`reached`); humans outside ``mask`` keep ``human_vel``.

    ``gaussian`` (Eq. 9): v_i <- Gamma(p_i) (p_i - p)/d_i for affected humans.
    ``evac`` (authors' ERVO simulator): v_i <- v_i + (p_i - p)/d_i, not clipped.
    ``steer``: v_i <- v_i + (p_i - p)/d_i capped at ``escape_speed`` (in the simulator this is the
    preferred velocity ORCA then makes collision-free; the predictor has no ORCA step).
    ``gain`` (..., N) in [0, 1] scales the reaction (the planner's belief that a pedestrian responds;
    None = the full reaction).
    """
    push = unit if gain is None else np.asarray(gain, dtype=float)[..., None] * unit
    if reaction == "gaussian":
        new = gaussian_influence(d, beep_range)[..., None] * unit
        if gain is not None:
            new = human_vel + np.asarray(gain, dtype=float)[..., None] * (new - human_vel)
    elif reaction == "steer":
        new = capped(human_vel + push, escape_speed)
    else:
        new = human_vel + push
    return np.where(mask[..., None], new, human_vel)
