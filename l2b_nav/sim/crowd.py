"""The crowd: all humans in one RVO2 (pyrvo) simulator, with the beep reaction on top."""
from __future__ import annotations

import numpy as np
import pyrvo

from . import beep as beep_model
from .config import EnvConfig

_to_tuple = pyrvo.Vector2.to_tuple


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
        speed = np.sqrt((pref * pref).sum(1, keepdims=True))
        scale = np.where(speed > self.cfg.human_v_pref, self.cfg.human_v_pref / np.maximum(speed, 1e-12), 1.0)
        return pref * scale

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
        cfg = self.cfg
        pref = self.preferred_velocities()
        mask = np.zeros(self.n, dtype=bool)
        unit = None
        if beep and self.n:
            mask, _, unit = beep_model.affected(self.positions, robot_pos, front, cfg.beep_range, cfg.beep_zone)
            mask &= self.responsive
            if cfg.reaction == "gaussian" and mask.any():
                escape, _ = beep_model.react(self.positions, pref, robot_pos, front, True, cfg.beep_range,
                                             "gaussian", cfg.beep_zone)
                pref = np.where(mask[:, None], escape, pref)  # unresponsive pedestrians keep their way
        sim = self._sim
        ids = range(self.n)
        steer = cfg.reaction == "steer" and mask.any()
        if steer:
            pref = np.where(mask[:, None], beep_model.capped(pref + unit, cfg.escape_speed), pref)
            for i in np.flatnonzero(mask):
                sim.set_agent_max_speed(int(i), cfg.escape_speed)
        for _ in map(sim.set_agent_pref_velocity, ids, pref.tolist()):  # hot path: no per-agent Python frame
            pass
        if self._robot_id is not None:
            rid = self._robot_id
            sim.set_agent_position(rid, (float(robot_pos[0]), float(robot_pos[1])))
            sim.set_agent_velocity(rid, (float(robot_vel[0]), float(robot_vel[1])))
            sim.set_agent_pref_velocity(rid, (float(robot_vel[0]), float(robot_vel[1])))
        sim.do_step()
        vel = np.array(list(map(_to_tuple, map(sim.get_agent_velocity, ids))), dtype=float).reshape(-1, 2)
        if steer:
            for i in np.flatnonzero(mask):
                sim.set_agent_max_speed(int(i), cfg.human_v_pref)
        if cfg.reaction == "evac" and mask.any():
            vel = vel + np.where(mask[:, None], unit, 0.0)
            for i in np.flatnonzero(mask):
                sim.set_agent_velocity(int(i), (float(vel[i, 0]), float(vel[i, 1])))
        # Positions follow the step's velocity exactly (RVO2 integrates p += v dt the same way).
        self.positions = self.positions + vel * cfg.time_step
        if cfg.reaction == "evac" and mask.any():
            for i in np.flatnonzero(mask):
                sim.set_agent_position(int(i), (float(self.positions[i, 0]), float(self.positions[i, 1])))
        self.velocities = vel
        return mask
