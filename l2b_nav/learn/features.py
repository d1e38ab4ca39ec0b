"""Rotated joint state (paper Eq. 10-11, CrowdNav's ``rotate``): x-axis towards the goal.

Self features  (6): d_g, v_pref, r_c, v_x, v_y, r_b      (Eq. 10 with r_b added)
Human features (7): p_x, p_y, v_x, v_y, r_i, d_i, r_c + r_i  (relative to the robot)
Response features (2, models with ``response_feature``): the robot's estimate that pedestrian i
reacts to a beep and whether it has been observed yet (``learn.response``); they are the robot's
belief, not the world's state, so V can learn that a pedestrian who ignored a beep stays in the way.
"""
from __future__ import annotations

import numpy as np
import torch

SELF_FIELDS = ("d_g", "v_pref", "radius", "vx", "vy", "r_b")
HUMAN_FIELDS = ("px", "py", "vx", "vy", "radius", "d", "radius_sum")
FEATURE_LAYOUT = "self:" + ",".join(SELF_FIELDS) + ";human:" + ",".join(HUMAN_FIELDS)
SELF_DIM, HUMAN_DIM = len(SELF_FIELDS), len(HUMAN_FIELDS)
RESPONSE_FIELDS = ("response", "observed")
FEATURE_LAYOUT_RESPONSE = FEATURE_LAYOUT + "," + ",".join(RESPONSE_FIELDS)
LAYOUTS = {FEATURE_LAYOUT: HUMAN_DIM, FEATURE_LAYOUT_RESPONSE: HUMAN_DIM + len(RESPONSE_FIELDS)}


def rotate(robot: np.ndarray, humans: np.ndarray, response: tuple[np.ndarray, np.ndarray] | None = None
           ) -> tuple[np.ndarray, np.ndarray]:
    """Robot full states (..., 10) and human states (..., N, 5) -> (self (..., 6), human (..., N, 7));
    with ``response`` = (estimate, observed), each (..., N), human features get those 2 columns too."""
    px, py, vx, vy, rc, gx, gy, vpref, _theta, rb = np.moveaxis(robot, -1, 0)
    dx, dy = gx - px, gy - py
    dg = np.sqrt(dx * dx + dy * dy)
    c = np.divide(dx, dg, out=np.ones_like(dx), where=dg > 1e-9)
    s = np.divide(dy, dg, out=np.zeros_like(dy), where=dg > 1e-9)
    self_f = np.stack([dg, vpref, rc, vx * c + vy * s, vy * c - vx * s, rb], axis=-1)
    c, s = c[..., None], s[..., None]
    rx, ry = humans[..., 0] - px[..., None], humans[..., 1] - py[..., None]
    hvx, hvy, hr = humans[..., 2], humans[..., 3], humans[..., 4]
    # each column written into one array (no per-column temporaries to stack, no concatenate)
    human_f = np.empty(humans.shape[:-1] + (HUMAN_DIM + (0 if response is None else len(RESPONSE_FIELDS)),))
    for k, column in enumerate((rx * c + ry * s, ry * c - rx * s, hvx * c + hvy * s, hvy * c - hvx * s, hr,
                                np.sqrt(rx * rx + ry * ry), hr + rc[..., None])):
        human_f[..., k] = column
    if response is not None:
        gain, observed = response
        human_f[..., HUMAN_DIM] = gain
        human_f[..., HUMAN_DIM + 1] = observed
    return self_f, human_f


def closest_only(human_f: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Mask keeping only the closest valid human (the crowd-agent state of Eq. 11), for ablation."""
    surface = np.where(mask, human_f[..., 5] - human_f[..., 6], np.inf)
    keep = np.zeros_like(mask)
    idx = np.argmin(surface, axis=-1)
    np.put_along_axis(keep, idx[..., None], True, axis=-1)
    return keep & mask


def to_tensors(self_f: np.ndarray, human_f: np.ndarray, mask: np.ndarray):
    return (torch.from_numpy(np.ascontiguousarray(self_f, dtype=np.float32)),
            torch.from_numpy(np.ascontiguousarray(human_f, dtype=np.float32)),
            torch.from_numpy(np.ascontiguousarray(mask, dtype=bool)))
