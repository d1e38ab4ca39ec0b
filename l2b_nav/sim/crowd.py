"""The crowd: all humans in one RVO2 (pyrvo) simulator, with the beep reaction on top."""
from __future__ import annotations

from collections import deque

import numpy as np
import pyrvo

from . import beep as beep_model
from .config import EnvConfig

_to_tuple = pyrvo.Vector2.to_tuple


def escape_units(rel: np.ndarray, d: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Eq. (9)'s unit escape vectors (p_i - p) / d_i of the humans in ``mask`` (0 elsewhere and where d_i <= 1e-9)."""
    unit = np.zeros_like(rel)
    away = mask & (d > 1e-9)
    unit[away] = rel[away] / d[away, None]
    return unit


class Crowd:
    """N ORCA pedestrians walking to their goals; optionally the robot as an extra ORCA agent."""

    def __init__(self, cfg: EnvConfig, starts: np.ndarray, goals: np.ndarray, radii: np.ndarray,
                 robot_radius: float | None = None, responsive: np.ndarray | None = None):
        self.cfg = cfg
        self.goals = np.asarray(goals, dtype=float).reshape(-1, 2)
        self.radii = np.asarray(radii, dtype=float)
        self.positions = np.asarray(starts, dtype=float).reshape(-1, 2).copy()
        self.velocities = np.zeros_like(self.positions)
        self.n = len(self.positions)
        self.robot_radius = robot_radius  # None: the robot is invisible to the crowd
        # who reacts to beeps at all (EnvConfig.compliance, drawn per episode); the robot does not observe it
        self.responsive = np.ones(self.n, dtype=bool) if responsive is None else np.asarray(responsive, bool).copy()
        self._sim = pyrvo.RVOSimulator(cfg.time_step, cfg.neighbor_dist, cfg.max_neighbors,
                                       cfg.time_horizon, cfg.time_horizon_obst,
                                       cfg.human_radius + cfg.rvo_radius_margin, cfg.human_v_pref)
        for p, r in zip(self.positions, self.radii):
            i = self._sim.add_agent((float(p[0]), float(p[1])))
            self._sim.set_agent_radius(i, float(r) + cfg.rvo_radius_margin)
        self._robot_id = None
        if robot_radius is not None:  # robot_visible: humans avoid it as a fellow ORCA agent
            self._robot_id = self._sim.add_agent((0.0, 0.0))
            self._sim.set_agent_radius(self._robot_id, robot_radius + cfg.rvo_radius_margin)
            self._sim.set_agent_max_speed(self._robot_id, cfg.v_pref)
        self._ids = range(self.n)
        self._nobody = np.zeros(self.n, dtype=bool)  # the mask of a step without a beep (read-only, shared)
        self._nobody.flags.writeable = False

    def clone(self) -> Crowd:
        """An independent copy (same positions, velocities, goals) for privileged lookahead."""
        twin = Crowd(self.cfg, self.positions, self.goals, self.radii, robot_radius=self.robot_radius,
                     responsive=self.responsive)
        for i, (vx, vy) in enumerate(self.velocities.tolist()):
            twin._sim.set_agent_velocity(i, (vx, vy))
        twin.velocities = self.velocities.copy()
        return twin

    def preferred_velocities(self) -> np.ndarray:
        """CrowdNav's humans: goal - position, normalised to v_pref when longer."""
        pref = self.goals - self.positions
        speed = np.sqrt((pref * pref).sum(1))
        # min(1, v / |p|) is v / |p| exactly where |p| > v and 1 elsewhere (as where(|p| > v, v / |p|, 1))
        pref *= np.minimum(self.cfg.human_v_pref / np.maximum(speed, 1e-12), 1.0)[:, None]
        return pref

    def step(self, robot_pos: np.ndarray, robot_vel: np.ndarray, front: np.ndarray, beep: bool) -> np.ndarray:
        """Advance one time step; returns the mask of humans that reacted to the beep.

        With ``reaction: gaussian`` the Eq. (9) escape velocity replaces the human's preferred
        velocity for this step, so ORCA still keeps humans apart while they flee. With
        ``reaction: evac`` ORCA runs as usual and the unit escape vector is added to the
        resulting velocity afterwards (not clipped), as in the authors' ERVO simulator. With
        ``reaction: steer`` the unit escape vector is added to the preferred velocity before ORCA
        and the pedestrian's speed is capped at ``escape_speed`` for this step, so beeped
        pedestrians still avoid each other. Unresponsive pedestrians (``responsive``) never react.
        """
        pref = self.preferred_velocities()
        mask = self._nobody
        if beep and self.n:
            mask, rel, d = self._reached(robot_pos, front)
        if mask.any():
            hit = np.flatnonzero(mask).tolist()
            vel = self._react(pref, mask, hit, escape_units(rel, d, mask), robot_pos, robot_vel, front)
        else:
            mask = self._nobody
            vel = self._orca_step(pref, robot_pos, robot_vel)
        # Positions follow the step's velocity exactly (RVO2 integrates p += v dt the same way).
        self.positions = self.positions + vel * self.cfg.time_step
        self.velocities = vel
        if mask is not self._nobody and self.cfg.reaction == "evac":
            sim = self._sim
            for i, p, v in zip(hit, self.positions[hit].tolist(), vel[hit].tolist()):
                sim.set_agent_velocity(i, v)
                sim.set_agent_position(i, p)
        return mask

    def _reached(self, robot_pos: np.ndarray, front: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Responsive humans that a beep reaches (Fig. 3), with their offsets from the robot and distances:
        ``beep.affected``'s mask for one robot in fewer array operations (the same sums)."""
        cfg = self.cfg
        rel = self.positions - robot_pos
        d = np.sqrt((rel * rel).sum(1))
        mask = d < cfg.beep_range
        if cfg.beep_zone == "front":
            mask &= (rel * front).sum(1) > 0.0
        mask &= self.responsive
        return mask, rel, d

    def _react(self, pref, mask, hit, unit, robot_pos, robot_vel, front) -> np.ndarray:
        """The ORCA step of humans ``hit`` (``mask``) reacting to a beep as ``cfg.reaction`` says; its velocities."""
        cfg = self.cfg
        sim = self._sim
        if cfg.reaction == "gaussian":  # Eq. (9): the escape velocity replaces the preferred one
            escape, _ = beep_model.react(self.positions, pref, robot_pos, front, True, cfg.beep_range, "gaussian",
                                         cfg.beep_zone)
            pref = np.where(mask[:, None], escape, pref)  # unresponsive pedestrians keep their way
        elif cfg.reaction == "steer":
            pref = np.where(mask[:, None], beep_model.capped(pref + unit, cfg.escape_speed), pref)
            for i in hit:
                sim.set_agent_max_speed(i, cfg.escape_speed)
        vel = self._orca_step(pref, robot_pos, robot_vel)
        if cfg.reaction == "steer":
            for i in hit:
                sim.set_agent_max_speed(i, cfg.human_v_pref)
        elif cfg.reaction == "evac":
            vel = vel + np.where(mask[:, None], unit, 0.0)
        return vel

    def _orca_step(self, pref: np.ndarray, robot_pos: np.ndarray, robot_vel: np.ndarray) -> np.ndarray:
        """Preferred velocities in, one ORCA step (the visible robot as an agent at its command), velocities out."""
        sim = self._sim
        deque(map(sim.set_agent_pref_velocity, self._ids, pref.tolist()), maxlen=0)  # no per-agent Python frame
        if self._robot_id is not None:
            rid = self._robot_id
            rv = (float(robot_vel[0]), float(robot_vel[1]))
            sim.set_agent_position(rid, (float(robot_pos[0]), float(robot_pos[1])))
            sim.set_agent_velocity(rid, rv)
            sim.set_agent_pref_velocity(rid, rv)
        sim.do_step()
        return np.array([*map(_to_tuple, map(sim.get_agent_velocity, self._ids))], dtype=float).reshape(-1, 2)
