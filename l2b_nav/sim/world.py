"""One episode of the crowd-navigation world: robot + crowd + reward + termination (ROS-free)."""
from __future__ import annotations

import copy
import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from .config import EnvConfig
from .crowd import Crowd
from .geometry import closest_distance
from .reward import reward_scalar
from .scenario import Scenario, circle_crossing

SUCCESS, COLLISION, TIMEOUT = "success", "collision", "timeout"


@dataclass
class StepResult:
    reward: float
    r_e: float
    r_s: float
    d_t: float  # surface distance to the closest pedestrian during the step (inf with no humans)
    beep: bool
    reacted: int  # humans that reacted to the beep
    human_overlaps: int  # pairs of humans overlapping after the step
    outcome: str | None  # success / collision / timeout, None while running


@dataclass
class EpisodeMetrics:
    """Per-episode figures: outcome, time, path length, beeps, discomfort steps, min separation."""

    outcome: str | None = None
    time: float = 0.0
    steps: int = 0
    path_length: float = 0.0
    beeps: int = 0
    discomfort_steps: int = 0
    min_separation: float = math.inf
    human_overlaps: int = 0
    reactions: int = 0  # beep reactions (pedestrians that reacted, summed over steps)
    crowd_delay: float | None = None  # set by sim.crowd_cost.crowd_delay (evaluation only)
    ret: float = 0.0
    trajectory: list = field(default_factory=list, repr=False)


def responsive_set(scenario: Scenario, compliance: float) -> np.ndarray:
    """Pedestrians that react to beeps in this episode: u_i < compliance (``Scenario.compliance_u``)."""
    n = len(scenario.human_starts)
    if scenario.compliance_u is None:
        return np.full(n, compliance > 0.0)
    return np.asarray(scenario.compliance_u) < compliance


class World:
    """Robot (holonomic, velocity set instantly, clipped to v_pref) among an ORCA crowd."""

    def __init__(self, cfg: EnvConfig, scenario: Scenario | None = None,
                 rng: np.random.Generator | None = None, record: bool = False):
        self.cfg = cfg
        if scenario is None:
            scenario = circle_crossing(cfg, rng if rng is not None else np.random.default_rng())
        self.scenario = scenario
        self.robot_pos = scenario.robot_start.astype(float).copy()
        self.robot_goal = scenario.robot_goal.astype(float).copy()
        self.robot_vel = np.zeros(2)
        self.crowd = Crowd(cfg, scenario.human_starts, scenario.human_goals, scenario.human_radii,
                           robot_radius=cfg.robot_radius if cfg.robot_visible else None,
                           responsive=responsive_set(scenario, cfg.compliance))
        self.human_arrival = np.full(self.crowd.n, np.nan)  # first time each pedestrian reached its goal
        self.time = 0.0
        self.done = False
        self.record = record
        self.metrics = EpisodeMetrics()
        self.last_beep = False
        if record:
            self._record()

    # -- observation ---------------------------------------------------------------------
    @property
    def human_pos(self) -> np.ndarray:
        return self.crowd.positions

    @property
    def human_vel(self) -> np.ndarray:
        return self.crowd.velocities

    @property
    def human_radii(self) -> np.ndarray:
        return self.crowd.radii

    def robot_state(self) -> np.ndarray:
        """Full robot state: px, py, vx, vy, radius, gx, gy, v_pref, theta, r_b."""
        c = self.cfg
        return np.array([*self.robot_pos, *self.robot_vel, c.robot_radius, *self.robot_goal,
                         c.v_pref, 0.0, c.beep_range])

    def human_states(self) -> np.ndarray:
        """Observable state of every human: px, py, vx, vy, radius (N, 5)."""
        return np.concatenate([self.human_pos, self.human_vel, self.human_radii[:, None]], axis=1)

    def closest_index(self) -> int:
        """Index of the pedestrian closest to the robot (surface distance), -1 if there is none."""
        if self.crowd.n == 0:
            return -1
        rel = self.human_pos - self.robot_pos
        x, y = rel[:, 0], rel[:, 1]
        return int(np.argmin(np.sqrt(x * x + y * y) - self.human_radii))

    def closest_human(self) -> np.ndarray:
        """Observable state of the closest pedestrian (crowd-agent state of Eq. 11), zeros if none."""
        i = self.closest_index()
        return np.zeros(5) if i < 0 else self.human_states()[i]

    # -- dynamics ------------------------------------------------------------------------
    def clone(self) -> World:
        """An independent copy of the current state (no trajectory recording): CrowdNav's
        ``onestep_lookahead`` reads the future from such a copy."""
        twin = copy.copy(self)
        twin.crowd = self.crowd.clone()
        twin.robot_pos, twin.robot_vel = self.robot_pos.copy(), self.robot_vel.copy()
        twin.human_arrival = self.human_arrival.copy()
        twin.metrics = dataclasses.replace(self.metrics, trajectory=[])
        twin.record = False
        return twin

    def clip_command(self, vx: float, vy: float) -> np.ndarray:
        v = np.array([vx, vy], dtype=float)
        if not np.isfinite(v).all():
            raise ValueError(f"robot command ({vx}, {vy}) is not finite; expected finite velocities in m/s")
        speed = math.hypot(v[0], v[1])
        if speed > self.cfg.v_pref:
            v *= self.cfg.v_pref / speed
        return v

    def step(self, vx: float, vy: float, beep: bool) -> StepResult:
        """Apply velocity (vx, vy) [m/s, map frame] and beep for one time step."""
        if self.done:
            raise RuntimeError("episode is over; start a new one")
        cfg = self.cfg
        v = self.clip_command(vx, vy)
        beep = bool(beep) and cfg.beep
        dt = cfg.time_step
        crowd = self.crowd
        p0_h = crowd.positions
        front = self._front(v) if beep else v
        mask = crowd.step(self.robot_pos, v, front, beep)
        if crowd.n:
            centre = closest_distance(p0_h - self.robot_pos, crowd.velocities - v, dt)
            d_t = float((centre - crowd.radii).min()) - cfg.robot_radius
        else:
            d_t = math.inf
        new_pos = self.robot_pos + v * dt
        self.time += dt
        to_goal = new_pos - self.robot_goal
        reached = math.hypot(to_goal[0], to_goal[1]) < cfg.robot_radius
        r_e, r_s = reward_scalar(d_t, reached, beep, self.time, cfg)
        if d_t < 0:
            outcome = COLLISION
        elif reached:
            outcome = SUCCESS
        elif self.time >= cfg.time_limit - 1e-9:
            outcome = TIMEOUT
        else:
            outcome = None
        overlaps = self._human_overlaps()
        self._mark_arrivals()
        m = self.metrics
        m.path_length += math.hypot(v[0], v[1]) * dt
        self.robot_pos, self.robot_vel, self.last_beep = new_pos, v, beep
        m.steps += 1
        m.time = self.time
        m.beeps += int(beep)
        m.discomfort_steps += int(d_t < cfg.discomfort_dist)
        m.min_separation = min(m.min_separation, d_t)
        m.human_overlaps += overlaps
        m.reactions += int(mask.sum())
        m.ret += r_e + r_s
        if outcome is not None:
            self.done = True
            m.outcome = outcome
        if self.record:
            self._record()
        return StepResult(r_e + r_s, r_e, r_s, d_t, beep, int(mask.sum()), overlaps, outcome)

    def _front(self, v: np.ndarray) -> np.ndarray:
        """beep.front_direction for one robot, in scalar arithmetic (same values, no array overhead)."""
        speed = math.sqrt(v[0] * v[0] + v[1] * v[1])
        if speed > 1e-9:
            return v / speed
        g = self.robot_goal - self.robot_pos
        gnorm = math.sqrt(g[0] * g[0] + g[1] * g[1])
        return g / gnorm if gnorm > 1e-9 else np.zeros(2)

    def _mark_arrivals(self) -> None:
        """Record the first time each pedestrian is within its radius of its goal (crowd_delay)."""
        new = np.isnan(self.human_arrival)
        if new.any():
            rel = self.human_pos - self.crowd.goals
            at_goal = (rel * rel).sum(1) < self.human_radii ** 2
            self.human_arrival[new & at_goal] = self.time

    def _human_overlaps(self) -> int:
        n = self.crowd.n
        if n < 2:
            return 0
        p = self.human_pos
        x, y = p[:, 0], p[:, 1]
        dx = x[:, None] - x
        dy = y[:, None] - y
        r = self.human_radii[:, None] + self.human_radii
        return (int(np.count_nonzero(dx * dx + dy * dy < r * r)) - n) // 2  # minus the n self-pairs

    def _record(self) -> None:
        self.metrics.trajectory.append((self.time, self.robot_pos.copy(), self.human_pos.copy(), self.last_beep))
