"""Closest approach of linearly moving discs within one time step."""
from __future__ import annotations

import numpy as np


def closest_distance(p_rel: np.ndarray, v_rel: np.ndarray, dt: float) -> np.ndarray:
    """Minimum of |p_rel + v_rel*t| over t in [0, dt] (centre distance), broadcasting over (..., 2)."""
    # Written per component (not .sum(-1) / np.clip): the same floating-point results, about twice as fast.
    px, py = p_rel[..., 0], p_rel[..., 1]
    vx, vy = v_rel[..., 0], v_rel[..., 1]
    vv = vx * vx + vy * vy
    pv = px * vx + py * vy
    t = np.minimum(np.maximum(-pv / np.maximum(vv, 1e-12), 0.0), dt)
    cx = px + vx * t
    cy = py + vy * t
    return np.sqrt(cx * cx + cy * cy)
