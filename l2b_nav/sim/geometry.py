"""Closest approach of linearly moving discs within one time step."""
from __future__ import annotations

import numpy as np


def closest_distance(p_rel: np.ndarray, v_rel: np.ndarray, dt: float) -> np.ndarray:
    """Minimum of |p_rel + v_rel*t| over t in [0, dt] (centre distance), broadcasting over (..., 2)."""
    vv = (v_rel * v_rel).sum(-1)
    pv = (p_rel * v_rel).sum(-1)
    t = np.clip(-pv / np.maximum(vv, 1e-12), 0.0, dt)
    closest = p_rel + v_rel * t[..., None]
    return np.sqrt((closest * closest).sum(-1))
