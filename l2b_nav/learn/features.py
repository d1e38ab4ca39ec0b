"""Rotated joint state (paper Eq. 10-11, CrowdNav's ``rotate``): x-axis towards the goal.

Self features  (6): d_g, v_pref, r_c, v_x, v_y, r_b      (Eq. 10 with r_b added)
Heading features (2, unicycle models): cos and sin of the heading relative to the goal direction (CrowdNav's
``rotate`` keeps theta for unicycles the same way); holonomic models have no such columns.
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
HEADING_FIELDS = ("cos_heading", "sin_heading")
FEATURE_LAYOUT_RESPONSE = FEATURE_LAYOUT + "," + ",".join(RESPONSE_FIELDS)


def feature_layout(response: bool, heading: bool) -> str:
    """The layout string a model records: holonomic layouts are today's, unicycle ones add the heading fields."""
    self_fields = SELF_FIELDS + (HEADING_FIELDS if heading else ())
    return ("self:" + ",".join(self_fields) + ";human:" + ",".join(HUMAN_FIELDS)
            + ("," + ",".join(RESPONSE_FIELDS) if response else ""))


#: every layout this code reads -> (self features, human features)
LAYOUTS = {feature_layout(r, h): (SELF_DIM + len(HEADING_FIELDS) * h, HUMAN_DIM + len(RESPONSE_FIELDS) * r)
           for r in (False, True) for h in (False, True)}


def rotate(robot: np.ndarray, humans: np.ndarray, response: tuple[np.ndarray, np.ndarray] | None = None,
           heading: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Robot full states (..., 10) and human states (..., N, 5) -> (self (..., 6), human (..., N, 7));
    with ``response`` = (estimate, observed), each (..., N), human features get those 2 columns too;
    with ``heading`` (unicycle models) self features get cos and sin of theta minus the goal direction."""
    px, py, vx, vy, rc, gx, gy, vpref, theta, rb = np.moveaxis(robot, -1, 0)
    dx, dy = gx - px, gy - py
    dg = np.sqrt(dx * dx + dy * dy)
    c = np.divide(dx, dg, out=np.ones_like(dx), where=dg > 1e-9)
    s = np.divide(dy, dg, out=np.zeros_like(dy), where=dg > 1e-9)
    columns = [dg, vpref, rc, vx * c + vy * s, vy * c - vx * s, rb]
    if heading:
        ct, st = np.cos(theta), np.sin(theta)
        columns += [ct * c + st * s, st * c - ct * s]
    self_f = np.stack(columns, axis=-1)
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
