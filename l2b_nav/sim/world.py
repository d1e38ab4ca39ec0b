"""One episode of the crowd-navigation world: robot + crowd + reward + termination (ROS-free)."""
from __future__ import annotations

import copy
import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from ..sense.sensor import Sensor
from .config import EnvConfig
from .crowd import Crowd
from .geometry import closest_distance
from .kinematics import arc, limit_holonomic_accel, limit_unicycle
from .reward import reward_scalar
from .scenario import Scenario, circle_crossing

SUCCESS, COLLISION, TIMEOUT = "success", "collision", "timeout"


@dataclass(slots=True)
class StepResult:
    reward: float
    r_e: float
    r_s: float
    d_t: float  # surface distance to the closest pedestrian during the step (inf with no humans)
    beep: bool
    reacted: int  # humans that reacted to the beep
    human_overlaps: int | None  # pairs of humans overlapping after the step (None: not measured)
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
    human_overlaps: int | None = 0  # None: not measured (World(measure_crowd=False))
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
    """Robot among an ORCA crowd; ``cfg.kinematics`` (``sim.kinematics``) says what :meth:`step`'s command is.

    Holonomic (the paper's robot): ``step(vx, vy, beep)``, a map-frame velocity clipped to v_pref (and with
    accel_max > 0 to its change per step); the heading stays 0. Unicycle: ``step(v, omega, beep)``, speed along the
    heading and turn rate, clipped to the limits; the robot starts facing its goal, moves along the exact arc,
    and its velocity in :meth:`robot_state` is v (cos theta, sin theta) at the end of the step (odometry's). Both:
    collisions, d_t and the crowd see the step's chord velocity (displacement / dt); :meth:`motion` gives a
    command's executed (u0, u1), chord velocity and end pose without stepping.

    ``measure_crowd``: also measure, every step, what only an evaluation of the crowd's cost reads
    (pedestrian pairs overlapping, each pedestrian's arrival time for ``sim.crowd_cost``); training
    worlds leave it off, ``eval.runner`` turns it on. Nothing else depends on it.
    """

    def __init__(self, cfg: EnvConfig, scenario: Scenario | None = None,
                 rng: np.random.Generator | None = None, record: bool = False, measure_crowd: bool = False):
        self.cfg = cfg
        if scenario is None:
            scenario = circle_crossing(cfg, rng if rng is not None else np.random.default_rng())
        self.scenario = scenario
        self.robot_pos = scenario.robot_start.astype(float).copy()
        self.robot_goal = scenario.robot_goal.astype(float).copy()
        self.robot_vel = np.zeros(2)
        self.robot_theta = 0.0  # heading [rad]; a unicycle starts facing its goal
        if cfg.unicycle:
            d = self.robot_goal - self.robot_pos
            self.robot_theta = math.atan2(float(d[1]), float(d[0]))
        self.robot_speed = self.robot_omega = 0.0  # a unicycle's executed (v, omega) of the last step
        self.crowd = Crowd(cfg, scenario.human_starts, scenario.human_goals, scenario.human_radii,
                           robot_radius=cfg.robot_radius if cfg.robot_visible else None,
                           responsive=responsive_set(scenario, cfg.compliance))
        self.human_arrival = np.full(self.crowd.n, np.nan)  # first time each pedestrian reached its goal
        self.time = 0.0
        self.done = False
        self.record = record
        self.measure_crowd = measure_crowd
        self.metrics = EpisodeMetrics(human_overlaps=0 if measure_crowd else None)
        self.last_beep = False
        #: the robot's people sensor (``sense.sensor``); None with the ideal sensor: it sees the world's state
        self.sensor = None if cfg.ideal_sensor else Sensor(cfg, scenario.sense_seed, self.crowd.n)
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
        return np.array((*self.robot_pos.tolist(), *self.robot_vel.tolist(), c.robot_radius,
                         *self.robot_goal.tolist(), c.v_pref, self.robot_theta,
                         c.beep_range))

    def human_states(self) -> np.ndarray:
        """Observable state of every human: px, py, vx, vy, radius (N, 5)."""
        return np.concatenate([self.human_pos, self.human_vel, self.human_radii[:, None]], axis=1)

    def observe(self) -> tuple[np.ndarray, np.ndarray | None]:
        """What the robot perceives now, once per decision: humans (M, 5) and their track ids (M,). With the ideal
        sensor every pedestrian's exact state (:meth:`human_states`) and ids None (row indices); else the
        detections of ``sense.sensor`` (range, field of view, occlusion, misses, noise) with tracked velocities."""
        if self.sensor is None:
            return self.human_states(), None
        return self.sensor.observe(self.time, self.robot_state(), self.human_pos, self.human_radii)

    def closest_index(self) -> int:
        """Index of the pedestrian closest to the robot (surface distance), -1 if there is none."""
        if self.crowd.n == 0:
            return -1
        rel = self.human_pos - self.robot_pos
        return int(np.argmin(np.sqrt((rel * rel).sum(1)) - self.human_radii))  # (x x + y y: the same sums)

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
        twin.sensor = copy.deepcopy(self.sensor)
        return twin

    def _clip(self, vx: float, vy: float) -> tuple[float, float]:
        """The command (vx, vy) as floats, scaled down to v_pref when faster; a non-finite one is an error."""
        vx, vy = float(vx), float(vy)
        if not (math.isfinite(vx) and math.isfinite(vy)):
            raise ValueError(f"robot command ({vx}, {vy}) is not finite; expected finite velocities in m/s")
        speed = math.hypot(vx, vy)
        if speed > self.cfg.v_pref:
            scale = self.cfg.v_pref / speed
            vx, vy = vx * scale, vy * scale
        return vx, vy

    def motion(self, u0: float, u1: float) -> tuple[tuple[float, float], tuple[float, float], tuple[float, float,
                                                                                                  float]]:
        """What command (u0, u1) does this step (see the class): ((u0, u1) executed, chord velocity (vx, vy),
        end pose (px, py, theta))."""
        cfg, dt = self.cfg, self.cfg.time_step
        px, py = self.robot_pos.tolist()
        if not cfg.unicycle:
            vx, vy = self._clip(u0, u1)
            if cfg.accel_max > 0.0:
                vx, vy = (float(x) for x in limit_holonomic_accel(cfg, vx, vy, *self.robot_vel.tolist()))
            return (vx, vy), (vx, vy), (px + vx * dt, py + vy * dt, self.robot_theta)
        v, w = float(u0), float(u1)
        if not (math.isfinite(v) and math.isfinite(w)):
            raise ValueError(f"robot command (v={v}, omega={w}) is not finite; expected finite m/s and rad/s")
        v, w = (float(x) for x in limit_unicycle(cfg, v, w, self.robot_speed, self.robot_omega))
        x2, y2, th2 = (float(x) for x in arc(px, py, self.robot_theta, v, w, dt))
        return (v, w), ((x2 - px) / dt, (y2 - py) / dt), (x2, y2, th2)

    def step(self, u0: float, u1: float, beep: bool) -> StepResult:
        """Apply command (u0, u1) and beep for one time step: (vx, vy) [m/s, map frame] for a holonomic robot,
        (v [m/s], omega [rad/s]) for a unicycle (see the class)."""
        if self.done:
            raise RuntimeError("episode is over; start a new one")
        cfg = self.cfg
        (c0, c1), (vx, vy), (px, py, theta) = self.motion(u0, u1)
        v = np.array((vx, vy))
        beep = bool(beep) and cfg.beep
        dt = cfg.time_step
        crowd = self.crowd
        p_rel = crowd.positions - self.robot_pos  # before the crowd moves
        front = self._front(v) if beep else v
        mask = crowd.step(self.robot_pos, v, front, beep)
        reacted = int(np.count_nonzero(mask)) if beep else 0
        d_t = self._closest_gap(p_rel, v)
        self.time += dt
        gx, gy = self.robot_goal.tolist()
        reached = math.hypot(px - gx, py - gy) < cfg.robot_radius
        r_e, r_s = reward_scalar(d_t, reached, beep, self.time, cfg)
        if d_t < 0:
            outcome = COLLISION
        elif reached:
            outcome = SUCCESS
        elif self.time >= cfg.t_lim - 1e-9:
            outcome = TIMEOUT
        else:
            outcome = None
        self.robot_pos, self.robot_vel, self.last_beep = np.array((px, py)), v, beep
        path = math.hypot(vx, vy) * dt
        if cfg.unicycle:
            self.robot_theta, self.robot_speed, self.robot_omega = theta, c0, c1
            self.robot_vel = np.array((c0 * math.cos(theta), c0 * math.sin(theta)))
            path = c0 * dt  # the arc's length
        overlaps = self._measure_crowd() if self.measure_crowd else None
        self._count(path, beep, d_t, reacted, r_e + r_s, outcome)
        if self.record:
            self._record()
        return StepResult(r_e + r_s, r_e, r_s, d_t, beep, reacted, overlaps, outcome)

    def _closest_gap(self, p_rel: np.ndarray, v: np.ndarray) -> float:
        """d_t of Eq. (6-7): the surface distance to the closest pedestrian during the step (inf with nobody)."""
        crowd = self.crowd
        if not crowd.n:
            return math.inf
        centre = closest_distance(p_rel, crowd.velocities - v, self.cfg.time_step)
        return float((centre - crowd.radii).min()) - self.cfg.robot_radius

    def _count(self, path: float, beep: bool, d_t: float, reacted: int, reward: float, outcome: str | None) -> None:
        """The step's share of the episode's figures (EpisodeMetrics)."""
        m = self.metrics
        m.path_length += path
        m.steps += 1
        m.time = self.time
        m.beeps += beep
        m.discomfort_steps += d_t < self.cfg.discomfort_dist
        m.min_separation = min(m.min_separation, d_t)
        m.reactions += reacted
        m.ret += reward
        if outcome is not None:
            self.done = True
            m.outcome = outcome

    def _measure_crowd(self) -> int:
        """The step's pedestrian overlaps (added to the episode's) and first arrivals; returns the overlaps."""
        overlaps = self._human_overlaps()
        self._mark_arrivals()
        self.metrics.human_overlaps += overlaps
        return overlaps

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
