"""Discrete action sets of design doc §3.3: holonomic (SARL 9, L2B-SARL 17) and unicycle (SARL 13, L2B-SARL 25)."""
from __future__ import annotations

import numpy as np

#: unicycle speeds as fractions of v_pref and turn rates as fractions of omega_max (CrowdNav's speeds x rotations,
#: ``cadrl.py build_action_space``, thinned to 2 x 5 so the lookahead stays fast), plus turning in place both ways
UNICYCLE_SPEEDS = (0.5, 1.0)
UNICYCLE_TURNS = (-1.0, -0.5, 0.0, 0.5, 1.0)
UNICYCLE_MOVES = len(UNICYCLE_SPEEDS) * len(UNICYCLE_TURNS) + 2


def action_table(beep: bool, v_pref: float = 1.0, kinematics: str = "holonomic", omega_max: float = 2.0
                 ) -> np.ndarray:
    """Rows (u0, u1, beep) for every action index: (vx, vy) m/s map frame (holonomic), (v, omega) (unicycle).

    Holonomic, 9-set: 0..7 move at v_pref in direction k*pi/4, 8 stand still.
    Holonomic, 17-set: 0..7 move without beep, 8..15 direction (k-8)*pi/4 with beep, 16 stand still.
    Unicycle (M = 12 moves): k = 0..9 speed UNICYCLE_SPEEDS[k // 5] * v_pref, turn UNICYCLE_TURNS[k % 5] *
    omega_max; 10 and 11 turn in place at -omega_max and +omega_max. 13-set: 0..11 moves, 12 stop; 25-set:
    0..11 moves, 12..23 move k-12 with beep, 24 stop.
    """
    if kinematics == "unicycle":
        moves = np.array([(s * v_pref, w * omega_max, 0.0) for s in UNICYCLE_SPEEDS for w in UNICYCLE_TURNS]
                         + [(0.0, -omega_max, 0.0), (0.0, omega_max, 0.0)])
        moves[np.abs(moves) < 1e-12] = 0.0
    else:
        angles = np.arange(8) * np.pi / 4
        moves = np.stack([v_pref * np.cos(angles), v_pref * np.sin(angles), np.zeros(8)], axis=1)
        moves[np.abs(moves) < 1e-12] = 0.0
    stop = np.zeros((1, 3))
    if not beep:
        return np.concatenate([moves, stop])
    beeps = moves.copy()
    beeps[:, 2] = 1.0
    return np.concatenate([moves, beeps, stop])


def num_actions(beep: bool, kinematics: str = "holonomic") -> int:
    moves = UNICYCLE_MOVES if kinematics == "unicycle" else 8
    return 2 * moves + 1 if beep else moves + 1
