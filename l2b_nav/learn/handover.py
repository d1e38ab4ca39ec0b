"""Two planners behind one robot: the robust model until the crowd is seen to obey beeps, then a beep-trusting one.

A robot cannot tell from positions alone whether the crowd around it obeys beeps; it learns it from the
responses it observes after its beeps (``learn.response``). The :class:`Handover` decides with the *robust*
planner (trained where a beep may fail) while it judges the crowd, beeping only where that planner would,
and hands over to the *trusting* planner (trained where every beep works, e.g.
``l2b_sarl_beta0.2_paperworld.pt``) once ``answers`` pedestrians have been observed, each with a mean observed
response of at least ``TRUST``. A pedestrian whose mean observed response is below
``REFUTE`` hands the robot back to the robust planner for the rest of the episode.
Both share one response tracker and one freezing-robot guard (the evidence and the progress are the robot's):
the trusting planner reads the robust planner's tracker, with *its* compliance prior and pooling. After a
handover within an episode it plans with that tracker's estimates and the step's collision check that never
trusts a pedestrian not yet seen to respond (``predictor.predict``).

With a ``site`` (``learn.site.SiteMemory``) the handover also remembers across episodes: each episode's observed
pedestrians join the site's memory when the next one starts, and a *trusted* site starts the episode with the
trusting planner as it was trained (the site's evidence stands in for the tracker's; a refuting pedestrian still
hands back), a *distrusted* one with the robust planner alone (no handover).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .planner import MODELS_DIR, Decision, Planner, check_observation
from .response import default_ids

#: the beep-trusting model of a handover by default (trained where every pedestrian obeys every beep)
TRUSTING_MODEL = "l2b_sarl_beta0.2_paperworld.pt"
#: every observed response at least this: the crowd is judged to obey beeps
TRUST = 0.8
#: a response below this: the crowd does not (the pedestrian ignored a beep it was reached by)
REFUTE = 0.5


def check_answers(value, name: str = "answers") -> int:
    """``answers`` is an integer >= 1 (observed responses before a handover)."""
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ValueError(f"{name}={value!r} is invalid: expected an integer >= 1 (observed responses before "
                         "the handover, e.g. 2)")
    return value


def _robust_setting(name: str, both: bool = False) -> property:
    """A setting of the robust planner (of both planners with ``both``), as on a :class:`Planner`: the policy
    node sets a decision maker's knobs and guards by these names."""
    def get(self):
        return getattr(self.robust, name)

    def put(self, value) -> None:
        setattr(self.robust, name, value)
        if both and self.trusting is not None:
            setattr(self.trusting, name, value)
    return property(get, put, doc=f"``{name}`` of the robust planner{' and the trusting one' if both else ''}.")


class Handover:
    """``decide`` of the robust planner while judging, of the trusting one after a handover."""

    # the shared tracker's settings (the trusting planner reads that tracker), the robust planner's lookahead,
    # the shared guard's window, and each planner's goal tie-break
    compliance_prior = _robust_setting("compliance_prior")
    response_pooling = _robust_setting("response_pooling")
    beep_outcomes = _robust_setting("beep_outcomes")
    stall_window = _robust_setting("stall_window")
    goal_tiebreak = _robust_setting("goal_tiebreak", both=True)

    def __init__(self, robust: Planner, trusting: Planner, answers: int = 2, site=None):
        """``answers``: observed responses before a handover; ``site``: a ``learn.site.SiteMemory``."""
        if trusting is None:
            raise ValueError("a handover needs a trusting planner to hand a crowd that obeys to")
        if not (robust.response_tracking and robust.env_cfg.beep) or not trusting.env_cfg.beep:
            raise ValueError("a handover needs L2B-SARL planners, the robust one with response tracking "
                             "(e.g. the bundled l2b_sarl_beta0.2.pt)")
        self.robust, self.trusting, self.site = robust, trusting, site
        self.answers = check_answers(answers)
        self.tracker, self.guard = robust.tracker, robust.guard
        trusting.share_robot(robust)  # it reads the shared tracker: its estimates and the unverified check
        self._decided = False
        self.reset()

    @property
    def env_cfg(self):
        """The robust planner's environment (what ``eval.runner`` builds the evaluation world from)."""
        return self.robust.env_cfg

    @property
    def actions(self):
        return self.robust.actions

    @property
    def meta(self) -> dict:
        """The robust model's metadata, with the trusting model's beside it."""
        trusting = self.trusting.meta or {}
        return {**(self.robust.meta or {}), "handover_to": {k: trusting.get(k) for k in ("policy", "beta", "env")}}

    def reset(self) -> None:
        """A new episode: the last one's pedestrians join the site's memory; nothing observed; judging, or as the
        site's verdict says."""
        if self.site is not None and self._decided:
            self.site.remember(self.responses())
        self._decided = False
        self.robust.reset()
        self.verdict = self.site.verdict() if self.site is not None else "unknown"
        self.state, self.handed_over, self.handed_back = "judging", None, None
        if self.verdict == "trusted":
            self.state, self.handed_over = "trusting", 0.0
        elif self.verdict == "distrusted":
            self.state = "robust"
        # a trusted site: the trusting planner as trained; a handover within the episode: with the tracker
        self.trusting.response_tracking = self.verdict != "trusted"

    def discard_episode(self) -> None:
        """Forget the decisions since :meth:`reset` without remembering them at the site (a warm-up, no episode)."""
        self._decided = False
        self.reset()

    def responses(self) -> list[float]:
        """Each observed pedestrian's mean observed response (``learn.response``)."""
        return [self.tracker._sum[i] / self.tracker._n[i] for i in self.tracker._n]

    def observe(self, robot: np.ndarray, humans: np.ndarray, t: float, ids) -> str:
        """Feed the observation to the tracker and the guard, and judge the crowd; returns the state."""
        self.tracker.observe(humans, ids)
        self.guard.observe(t, math.hypot(robot[5] - robot[0], robot[6] - robot[1]))
        seen = self.responses()
        if self.state != "robust" and any(r < REFUTE for r in seen):
            self.state, self.handed_back = "robust", t
        elif self.state == "judging" and len(seen) >= self.answers and min(seen) >= TRUST:
            self.state, self.handed_over = "trusting", t
        return self.state

    def decide(self, robot_state, humans, t: float = 0.0, ids=None, observe: bool = True,
               record: bool = True) -> Decision:
        """One decision (the :meth:`Planner.decide` contract, one robot; call :meth:`reset` per episode):
        ``observe=False`` on an observation already seen, ``record=False`` when the caller reports the command
        it sent with :meth:`record`; with both False nothing changes (the policy node's prewarm)."""
        robot = np.asarray(robot_state, dtype=float).reshape(10)
        humans = np.asarray(humans, dtype=float).reshape(-1, 5)
        check_observation(robot, humans, t)  # before the tracker learns from it
        ids = default_ids(humans, ids)
        if observe:
            self._decided = True
            self.observe(robot, humans, t, ids)
        return self.act(robot, humans, t, ids, record)

    def act(self, robot: np.ndarray, humans: np.ndarray, t: float, ids, record: bool = True) -> Decision:
        """The decision of the current state on an observation :meth:`observe` has seen, recorded for the
        tracker (whom its beep reached)."""
        planner = self.trusting if self.state == "trusting" else self.robust
        d = planner.decide(robot, humans, t, ids=ids, observe=False, record=False)
        if record:
            self.tracker.record(robot, humans, ids, d.vx, d.vy, d.beep)
        return d

    def record(self, robot_state, humans, vx: float, vy: float, beep: bool, ids=None) -> None:
        """The command actually sent after ``decide(..., record=False)`` (:meth:`Planner.record`)."""
        self.robust.record(robot_state, humans, vx, vy, beep, ids)


def model_file(name: str | Path) -> Path:
    """A model given as a path, or as the name of a file of ``l2b_nav/models`` (e.g. l2b_sarl_beta0.2.pt)."""
    path = Path(name)
    return path if path.is_file() or path.is_absolute() or len(path.parts) > 1 else MODELS_DIR / path
