"""Discrete action sets of design doc §3.3 (SARL: 9 actions, L2B-SARL: 17 actions)."""
from __future__ import annotations

import numpy as np


def action_table(beep: bool, v_pref: float = 1.0) -> np.ndarray:
    """Rows (vx, vy, beep) for every action index.

    9-set: 0..7 move at v_pref in direction k*pi/4, 8 stand still.
    17-set: 0..7 move without beep, 8..15 direction (k-8)*pi/4 with beep, 16 stand still.
    """
    angles = np.arange(8) * np.pi / 4
    moves = np.stack([v_pref * np.cos(angles), v_pref * np.sin(angles), np.zeros(8)], axis=1)
    moves[np.abs(moves) < 1e-12] = 0.0
    stop = np.zeros((1, 3))
    if not beep:
        return np.concatenate([moves, stop])
    beeps = moves.copy()
    beeps[:, 2] = 1.0
    return np.concatenate([moves, beeps, stop])


def num_actions(beep: bool) -> int:
    return 17 if beep else 9
