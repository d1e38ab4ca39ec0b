"""One-step crowd predictor a real robot can run: constant velocity, plus the beep reaction.

For every environment b and candidate action a it predicts the next joint state and the
reward R(s, a) with the environment's own reward code (``l2b_nav.sim.reward``).
"""
from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from ..sim import beep as beep_model
from ..sim.config import EnvConfig
from ..sim.geometry import closest_distance
from ..sim.kinematics import arc, heading_speed, limit_holonomic_accel, limit_unicycle
from ..sim.reward import reward


@dataclass
class Lookahead:
    robot: np.ndarray  # (B, A, 10) predicted robot states
    humans: np.ndarray  # (B, A, N, 5) predicted human states
    reward: np.ndarray  # (B, A) R_e + R_s of the transition
    terminal: np.ndarray  # (B, A) predicted collision or arrival
    collided: np.ndarray  # (B, A) predicted collision (the world scores a collision before an arrival)
    reach: tuple | None = None  # the beep's geometry (:func:`beep_reach`) when the reaction was predicted
    command: np.ndarray | None = None  # (B, A, 2) the command each action executes after the limits
    velocity: np.ndarray | None = None  # (B, A, 2) the robot's chord velocity over the step (map frame)


def robot_motion(cfg: EnvConfig, actions: np.ndarray, robot: np.ndarray, omega: np.ndarray | None = None):
    """(command (B, A, 2), chord velocity (B, A, 2), next position (B, A, 2), next heading (B, A)) of every action
    for robots (B, 10), with ``World.motion``'s rule (``sim.kinematics``); ``omega`` (B,): the current turn rates
    (unicycle with angular_accel_max only; default 0). Holonomic without accel_max: the table itself."""
    b, a = robot.shape[0], actions.shape[0]
    dt = cfg.time_step
    pos = robot[:, None, 0:2]
    theta = robot[:, None, 8]
    if not cfg.unicycle:
        if cfg.accel_max > 0.0:
            vx, vy = limit_holonomic_accel(cfg, actions[None, :, 0], actions[None, :, 1], robot[:, None, 2],
                                           robot[:, None, 3])
            v_a = np.stack([vx, vy], axis=-1)
        else:
            v_a = np.broadcast_to(actions[None, :, :2], (b, a, 2))
        return v_a, v_a, pos + v_a * dt, np.broadcast_to(theta, (b, a))
    w_prev = np.zeros((b, 1)) if omega is None else np.asarray(omega, dtype=float).reshape(b, 1)
    v, w = limit_unicycle(cfg, actions[None, :, 0], actions[None, :, 1], heading_speed(robot)[:, None], w_prev)
    v, w = np.broadcast_to(v, (b, a)), np.broadcast_to(w, (b, a))
    x2, y2, th2 = arc(robot[:, None, 0], robot[:, None, 1], theta, v, w, dt)
    new_pos = np.stack([x2, y2], axis=-1)
    return np.stack([v, w], axis=-1), (new_pos - pos) / dt, new_pos, th2


def predict(cfg: EnvConfig, actions: np.ndarray, robot: np.ndarray, humans: np.ndarray, mask: np.ndarray,
            t: np.ndarray, gain: np.ndarray | None = None,
            verified: np.ndarray | None = None, omega: np.ndarray | None = None) -> Lookahead:
    """robot (B, 10), humans (B, N, 5), mask (B, N), t (B,) seconds; actions (A, 3) = (u0, u1, beep) of
    ``sim.actions`` (holonomic (vx, vy), unicycle (v, omega)); the robot moves as the world moves it
    (:func:`robot_motion`; ``omega`` (B,) the current turn rates, for angular_accel_max).

    Pedestrians keep their velocity; a beep adds the reaction of ``cfg.reaction`` to those it
    reaches (``sim.beep.react``). Where the simulator's reaction acts on ORCA's output or its
    preferred velocity, this is an approximation: evac adds the push to ORCA's new velocity in
    the world but to the current velocity here, and steer's ORCA step (which keeps pedestrians
    apart) is not modelled. ``gain`` (B, N) scales each pedestrian's reaction (the response
    estimate of ``learn.response``); with ``verified`` (B, N) the collision and discomfort
    distance d_t is the worse of the predicted step and the step in which pedestrians not yet
    verified do not react (a beep is never trusted to clear the way before it has been seen to)."""
    b, a = robot.shape[0], actions.shape[0]
    dt = cfg.time_step
    pos, goal = robot[:, None, 0:2], robot[:, None, 5:7]  # (B, 1, 2)
    command, v_a, new_pos, theta = robot_motion(cfg, actions, robot, omega)
    beeps = np.broadcast_to(actions[None, :, 2] > 0.5, (b, a))
    h_pos = np.broadcast_to(humans[:, None, :, 0:2], (b, a) + humans.shape[1:2] + (2,))
    h_vel_still = np.broadcast_to(humans[:, None, :, 2:4], h_pos.shape)
    reach = beep_reach(cfg, actions, robot, humans, v_a)
    h_vel = crowd_velocities(cfg, actions, robot, humans, gain, reach) if reach is not None else h_vel_still
    radii = humans[:, None, :, 4]
    surface = _surface(pos, v_a, h_pos, h_vel, radii, robot[:, None, None, 4], mask, dt)  # (B, A, N)
    if verified is not None and beeps.any() and not verified[mask].all():
        # silent actions push nobody: only the beeping columns change, and only for unverified pedestrians
        beeping = np.flatnonzero(actions[:, 2] > 0.5)
        loud = surface[:, beeping]
        still = _unreacted_surface(surface, actions, beeping, pos, v_a, h_pos, h_vel_still, radii,
                                   robot[:, None, None, 4], mask, dt)
        surface[:, beeping] = np.where(verified[:, None, :], loud, np.minimum(loud, still))
    d_t = surface.min(axis=-1) if surface.shape[-1] else np.full(surface.shape[:2], np.inf)
    reached = np.sqrt(((new_pos - goal) ** 2).sum(-1)) < robot[:, None, 4]
    r_e, r_s = reward(d_t, reached, beeps, t[:, None] + dt, cfg)
    next_robot = np.empty((b, a, 10))
    next_robot[..., 0:2], next_robot[..., 2:4], next_robot[..., 4:] = new_pos, v_a, robot[:, None, 4:]
    if cfg.unicycle:  # the heading turns; the velocity is v (cos theta', sin theta'), as the world's
        next_robot[..., 8] = theta
        next_robot[..., 2], next_robot[..., 3] = command[..., 0] * np.cos(theta), command[..., 0] * np.sin(theta)
    collided = d_t < 0
    return Lookahead(next_robot, step_humans(humans[:, None], h_vel, dt), r_e + r_s, reached | collided, collided,
                     reach, command, v_a)


def crowd_velocities(cfg: EnvConfig, actions: np.ndarray, robot: np.ndarray, humans: np.ndarray,
                     gain: np.ndarray | None = None, reach: tuple | None = None) -> np.ndarray:
    """(B, A, N, 2) the velocity :func:`predict` gives each pedestrian under each action: its own, plus for a
    beep the reaction of ``cfg.reaction`` (``sim.beep.respond``) scaled by ``gain`` (B, N). ``reach`` is the
    beep's geometry from :func:`beep_reach` for these actions (computed here when None): the planner passes it
    to try several gains on one beep without recomputing the directions and distances."""
    if reach is None:
        reach = beep_reach(cfg, actions, robot, humans)
        if reach is None:  # no beeping action: everyone keeps their velocity
            shape = (robot.shape[0], actions.shape[0]) + humans.shape[1:2] + (2,)
            return np.broadcast_to(humans[:, None, :, 2:4], shape)
    scale = None if gain is None else gain[:, None, :]
    return beep_model.respond(humans[:, None, :, 2:4], *reach, cfg.beep_range, cfg.reaction, cfg.escape_speed, scale)


def beep_reach(cfg: EnvConfig, actions: np.ndarray, robot: np.ndarray, humans: np.ndarray,
               v_a: np.ndarray | None = None) -> tuple | None:
    """(mask (B, A, N), d (B, 1, N), unit (B, 1, N, 2)) of ``sim.beep.reached`` for each action, or None when no
    action beeps. A beep sounds from the robot's current position whatever the action, so distances and escape
    directions are computed once per robot; only the front half-disc differs per action: it faces the step's
    chord velocity ``v_a`` (B, A, 2) (default: :func:`robot_motion`'s), as in the world."""
    beeps = np.broadcast_to(actions[None, :, 2] > 0.5, (robot.shape[0], actions.shape[0]))
    if not beeps.any():
        return None
    pos, goal = robot[:, None, 0:2], robot[:, None, 5:7]  # (B, 1, 2)
    if v_a is None:
        v_a = robot_motion(cfg, actions, robot)[1]
    front = beep_model.front_direction(v_a, goal - pos)  # (B, A, 2)
    return beep_model.reached(humans[:, None, :, 0:2], pos, front, beeps, cfg.beep_range, cfg.beep_zone)


def step_humans(humans: np.ndarray, h_vel: np.ndarray, dt: float) -> np.ndarray:
    """Pedestrian states (..., N, 5) after one step at velocities ``h_vel`` (..., N, 2); ``humans`` broadcasts."""
    out = np.empty(h_vel.shape[:-1] + (5,))
    out[..., 0:2], out[..., 2:4], out[..., 4] = humans[..., 0:2] + h_vel * dt, h_vel, humans[..., 4]
    return out


def _surface(pos, v_a, h_pos, h_vel, radii, robot_radius, mask, dt) -> np.ndarray:
    """(B, A, N) smallest surface distance to each pedestrian during the step (inf for padding)."""
    centre = closest_distance(h_pos - pos[:, :, None, :], h_vel - v_a[:, :, None, :], dt)
    return np.where(mask[:, None, :], centre - radii - robot_radius, np.inf)


@functools.lru_cache(maxsize=8)
def _silent_twins(table: bytes, shape: tuple) -> np.ndarray:
    """Per action, the first silent action with the same velocity (-1: none); ``table`` is the (A, 3) action table."""
    actions = np.frombuffer(table).reshape(shape)
    silent = np.flatnonzero(actions[:, 2] <= 0.5)
    twins = np.full(len(actions), -1)
    for a in range(len(actions)):
        match = silent[np.all(actions[silent, :2] == actions[a, :2], axis=1)]
        twins[a] = match[0] if len(match) else -1
    return twins


def _unreacted_surface(surface, actions, beeping, pos, v_a, h_pos, h_vel_still, radii, robot_radius, mask, dt):
    """(B, len(beeping), N) surface distances of the ``beeping`` actions in the step where nobody reacts.

    A beeping action moving like a silent action of the set (17-set: action k + 8 moves like action
    k) takes that silent action's column of ``surface``, where nobody reacts; other actions compute
    theirs afresh."""
    twins = _silent_twins(actions.tobytes(), actions.shape)[beeping]
    paired = twins >= 0
    still = np.empty(surface.shape[:1] + (len(beeping),) + surface.shape[2:])
    still[:, paired] = surface[:, twins[paired]]
    if not paired.all():
        fresh = beeping[~paired]
        still[:, ~paired] = _surface(pos, v_a[:, fresh], h_pos[:, fresh], h_vel_still[:, fresh], radii, robot_radius,
                                     mask, dt)
    return still
