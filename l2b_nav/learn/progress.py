"""The freezing-robot guard and the goal tie-break: decision-time checks that the robot makes progress to its goal.

The value network does not see time (Eq. 10), and far from the goal beside pedestrians who stand still (people
who reached their own goals) its values for every action can lie within a few hundredths of each other. There the
greedy choice can be to stop, and stopping leads back to the same state: the robot stands still until the time
limit (the 1.6-3.0 % of N = 5 timeouts of docs/lab_log.md). The guard watches the distance to the goal
at each observation. When it has fallen by less than ``progress`` metres over the last ``window`` seconds, the
guard engages, and while it is engaged and every pedestrian within ``quiet_radius`` of the robot moves slower than
``quiet_speed`` (a scene the one-step constant-velocity prediction gets right), the planner chooses the best-scored
action among those that bring the robot closer to its goal and are not predicted to collide. If there is no such
action, it keeps its own choice. The guard disengages once the robot is ``release`` metres closer than where it
engaged. It never acts among moving pedestrians, where waiting for a gap may be right (there, forcing progress
collided: docs/lab_log.md).

The goal tie-break (``goal_tiebreak``, a margin of the lookahead value; 0 = off) is the same idea where nobody is
near: when no pedestrian's centre is within ``FREE_RADIUS`` of the robot's, the planner takes, among the actions
that score within the margin of the best one (and that the guard allows, if it is engaged), the one whose
predicted next position is nearest the goal. The value network's scores of nearby headings differ by thousandths
there, and the greedy choice wanders (0.1-0.15 s of the N = 5 time on validation, 0.02-0.05 s on test:
docs/lab_log.md). Among people the same margins decide how cautious the robot is, and the tie-break never acts
there (where it did, it collided).

Only observations are used (the robot's position, its goal and the pedestrians' positions and velocities), so the
same code runs in the evaluator and in the ROS policy node. Training does not use it: it is a layer over the learnt
decision, like a navigation stack's progress checker.
"""
from __future__ import annotations

import math

import numpy as np

#: an action counts as progress if it brings the robot at least this much closer to its goal [m]
MIN_STEP_PROGRESS = 0.05
#: the window chosen on validation (docs/lab_log.md) and the default of the policy node and of ``demo``;
#: ``eval``, ``robustness`` and training keep 0 (off), so every table of docs/results.md stays reproducible
DEPLOYED_WINDOW = 2.0
#: the guard's thresholds (ProgressGuard's defaults): progress expected per window and release distance [m], the
#: quiet scene's radius [m] and speed [m/s]
PROGRESS, RELEASE, QUIET_RADIUS, QUIET_SPEED = 0.5, 1.0, 3.0, 0.3


#: the goal tie-break acts only where no pedestrian's centre is within this distance of the robot's [m]
FREE_RADIUS = 2.0
#: the goal tie-break's margin chosen on validation (docs/lab_log.md) and the default of the policy node and of
#: ``demo``; ``eval``, ``robustness`` and training keep 0 (off)
DEPLOYED_TIEBREAK = 0.01


def check_tiebreak(margin, name: str = "goal_tiebreak") -> float:
    """``goal_tiebreak``, a margin of the lookahead value in [0, 1], 0 = off: a one-line error naming ``name`` (the
    setting or its command-line flag) for anything else."""
    if isinstance(margin, bool) or not isinstance(margin, (int, float)) or not 0.0 <= margin <= 1.0 \
            or math.isnan(margin):
        raise ValueError(f"{name}={margin!r} is invalid: expected a value margin in [0, 1] (0 = off, e.g. 0.01)")
    return float(margin)


def free(robot: np.ndarray, humans: np.ndarray, radius: float = FREE_RADIUS) -> bool:
    """No pedestrian of ``humans`` (N, 5) has its centre within ``radius`` of ``robot``'s."""
    return not bool((np.hypot(humans[:, 0] - robot[0], humans[:, 1] - robot[1]) < radius).any())


def goal_tiebreak(candidates: np.ndarray, scores: np.ndarray, next_robot: np.ndarray, margin: float) -> int:
    """Among the action indices ``candidates`` whose ``scores`` (A,) lie within ``margin`` of their best, the one
    whose predicted robot state ``next_robot`` (A, 10) is nearest its goal; equal distances (a beep and its silent
    twin): the higher score."""
    s = scores[candidates]
    near = candidates[s >= s.max() - margin]
    d = np.hypot(next_robot[near, 5] - next_robot[near, 0], next_robot[near, 6] - next_robot[near, 1])
    return int(near[np.lexsort((-scores[near], np.round(d, 9)))[0]])


def summary(window: str = "this long") -> str:
    """The guard in one sentence for help texts, with its thresholds."""
    return (f"after {window} without {PROGRESS:g} m of progress towards the goal, while every pedestrian within "
            f"{QUIET_RADIUS:g} m moves slower than {QUIET_SPEED:g} m/s, take the best-scored action that makes "
            f"progress without a predicted collision, until {RELEASE:g} m closer")


def check_window(window, name: str = "stall_window") -> float:
    """``stall_window`` in seconds, 0 = off: a one-line error naming ``name`` (the setting or its command-line flag)
    for anything else."""
    if isinstance(window, bool) or not isinstance(window, (int, float)) or not 0.0 <= window <= 60.0 \
            or math.isnan(window):
        raise ValueError(f"{name}={window!r} is invalid: expected seconds in [0, 60] (0 = off, e.g. 2.0)")
    return float(window)


class ProgressGuard:
    """Progress towards the goal of one robot over one episode; ``window`` 0 switches it off."""

    def __init__(self, window: float = 0.0, progress: float = PROGRESS, release: float = RELEASE,
                 quiet_radius: float = QUIET_RADIUS, quiet_speed: float = QUIET_SPEED):
        self.window = check_window(window)
        self.progress, self.release = float(progress), float(release)
        self.quiet_radius, self.quiet_speed = float(quiet_radius), float(quiet_speed)
        self.reset()

    def reset(self) -> None:
        """A new episode (or a new goal): no history, not engaged."""
        self._history: list[tuple[float, float]] = []  # (t, distance to the goal), oldest first
        self._engaged_at: float | None = None  # distance to the goal when the guard engaged

    @property
    def engaged(self) -> bool:
        return self._engaged_at is not None

    def observe(self, t: float, d_goal: float) -> None:
        """The robot is ``d_goal`` metres from its goal at time ``t``; a time before the last one starts afresh."""
        if self.window <= 0.0:
            return
        if self._history and t < self._history[-1][0]:
            self.reset()
        self._history.append((float(t), float(d_goal)))
        # keep the newest observation at least `window` old and all after it, whatever the observation rate
        cutoff = t - self.window + 1e-9
        while len(self._history) > 1 and self._history[1][0] <= cutoff:
            del self._history[0]
        if self._engaged_at is not None:
            if d_goal < self._engaged_at - self.release:
                self._engaged_at = None
            return
        if self._history[0][0] <= cutoff and self._history[0][1] - d_goal < self.progress:
            self._engaged_at = float(d_goal)

    def quiet(self, robot: np.ndarray, humans: np.ndarray) -> bool:
        """No pedestrian of ``humans`` (N, 5) within ``quiet_radius`` of ``robot`` moves at ``quiet_speed`` or more."""
        near = np.hypot(humans[:, 0] - robot[0], humans[:, 1] - robot[1]) < self.quiet_radius
        return not bool((np.hypot(humans[near, 2], humans[near, 3]) >= self.quiet_speed).any())

    def allowed(self, robot: np.ndarray, humans: np.ndarray, next_robot: np.ndarray,
                collides: np.ndarray) -> np.ndarray | None:
        """The actions the planner may choose now, (A,) bool, or None for all of them: while engaged in a quiet
        scene, those whose predicted robot state ``next_robot`` (A, 10) is closer to the goal and that are not
        predicted to collide (``collides`` (A,)); None where no action is both."""
        if self._engaged_at is None or not self.quiet(robot, humans):
            return None
        d_now = math.hypot(robot[5] - robot[0], robot[6] - robot[1])
        d_next = np.hypot(next_robot[:, 5] - next_robot[:, 0], next_robot[:, 6] - next_robot[:, 1])
        ok = (d_next < d_now - MIN_STEP_PROGRESS) & ~collides
        return ok if ok.any() else None
