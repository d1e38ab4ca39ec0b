"""The crowd's cost of the robot's beeps: extra time pedestrians need to reach their goals.

``crowd_delay`` compares the episode's crowd with the same case's crowd in which the robot never
beeps. The robot is invisible to pedestrians (``robot_visible: false``), so that replay is the
crowd's undisturbed flow. Both crowds keep walking without beeps after the robot's episode ends
until every pedestrian has arrived or ``cap`` seconds have passed since the start; a pedestrian
not at its goal by then counts as arriving at the cap. (With ``robot_visible: true`` the
replay has no robot at all, so the delay then also counts the detours the robot itself caused.)
"""
from __future__ import annotations

import numpy as np

from .crowd import Crowd
from .world import World

#: default cap of the crowd's walk, in multiples of the time limit (2 x 25 s = 50 s; undisturbed
#: pedestrians cross the 4 m circle in about 8-10 s)
CAP_TIME_LIMITS = 2.0


def arrival_times(crowd: Crowd, t0: float, arrived: np.ndarray, cap: float) -> np.ndarray:
    """Step ``crowd`` without beeps from time t0 until everyone has an arrival time or t = cap."""
    arrived = arrived.copy()
    dt = crowd.cfg.time_step
    far = np.array([1e6, 1e6])  # where a visible robot goes once its episode is over
    t = t0
    while np.isnan(arrived).any() and t < cap - 1e-9:
        crowd.step(far, np.zeros(2), np.zeros(2), False)
        t += dt
        rel = crowd.positions - crowd.goals
        at_goal = (rel * rel).sum(1) < crowd.radii ** 2
        arrived[np.isnan(arrived) & at_goal] = t
    return np.where(np.isnan(arrived), cap, arrived)


def crowd_delay(world: World, cap: float | None = None) -> float:
    """Mean extra seconds the pedestrians of a finished episode need to reach their goals, against
    the same case without beeps (0.0 with no pedestrians); needs a world built with ``measure_crowd=True``."""
    if not world.measure_crowd:
        raise ValueError("crowd_delay needs the pedestrians' arrival times: build the World with measure_crowd=True")
    if world.crowd.n == 0 or (world.metrics.reactions == 0 and not world.cfg.robot_visible):
        return 0.0  # nobody reacted and the robot is invisible: this crowd is the undisturbed one
    cap = CAP_TIME_LIMITS * world.cfg.t_lim if cap is None else float(cap)
    sc = world.scenario
    actual = arrival_times(world.crowd.clone(), world.time, world.human_arrival, cap)
    undisturbed = arrival_times(Crowd(world.cfg, sc.human_starts, sc.human_goals, sc.human_radii),
                                0.0, np.full(world.crowd.n, np.nan), cap)
    return float(np.mean(actual - undisturbed))
