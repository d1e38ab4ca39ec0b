"""Two planners behind one robot: the robust model until the crowd is seen to obey beeps, then a beep-trusting one.

A robot cannot tell from positions alone whether the crowd around it obeys beeps; it learns it from the
responses it observes after its beeps (``learn.response``). The :class:`Handover` decides with the *robust*
planner (trained where a beep may fail) while it judges the crowd, probing with a beep a pedestrian not yet
seen to respond when a step would otherwise be silent, and hands over to the *trusting* planner (trained
where every beep works, e.g. ``l2b_sarl_beta0.2_paperworld.pt``) once ``answers`` pedestrians have been observed,
each with a mean observed response of at least ``TRUST``. A pedestrian whose mean observed response is below
``REFUTE`` hands the robot back to the robust planner for the rest of the episode.
Both share one response tracker and one freezing-robot guard (the evidence and the progress are the robot's):
the trusting planner reads the robust planner's tracker, with *its* compliance prior and pooling. After a
handover it plans, by default (guarded), with that tracker's estimates and the step's collision check that never
trusts a pedestrian not yet seen to respond (``predictor.predict``); ``guarded=False`` plans without a tracker
(every beep obeyed at once, no such check), as a model trained without response tracking was.

:func:`warm_up` runs the judging phase alone on a simulated world, so that a trusting planner can be trained
on the states in which a handover happens (``TrainConfig.handover_from``); the learner's tracker then continues
the driver's evidence and settings, as the deployed trusting planner reads the driver's tracker.

With a ``site`` (``learn.site.SiteMemory``) the handover also remembers across episodes: each episode's observed
pedestrians join the site's memory when the next one starts, and a *trusted* site starts the episode with the
trusting planner as it was trained (the site's evidence stands in for the tracker's; a refuting pedestrian still
hands back), a *distrusted* one with the robust planner alone (no probes, no handover).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..sim.actions import with_beep
from .planner import MODELS_DIR, Decision, Planner, check_observation, load_planner
from .progress import DEPLOYED_TIEBREAK, DEPLOYED_WINDOW
from .response import default_ids

#: the beep-trusting model of a handover by default (trained where every pedestrian obeys every beep)
TRUSTING_MODEL = "l2b_sarl_beta0.2_paperworld.pt"
#: every observed response at least this: the crowd is judged to obey beeps
TRUST = 0.8
#: a response below this: the crowd does not (the pedestrian ignored a beep it was reached by)
REFUTE = 0.5


def check_answers(value, name: str = "handover_answers") -> int:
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
    """``decide`` of the robust planner while judging (with probes), of the trusting one after a handover."""

    # the shared tracker's settings (the trusting planner reads that tracker), the robust planner's lookahead,
    # the shared guard's window, and each planner's goal tie-break
    compliance_prior = _robust_setting("compliance_prior")
    response_pooling = _robust_setting("response_pooling")
    beep_outcomes = _robust_setting("beep_outcomes")
    stall_window = _robust_setting("stall_window")
    goal_tiebreak = _robust_setting("goal_tiebreak", both=True)

    def __init__(self, robust: Planner, trusting: Planner | None, answers: int = 2, probe: bool = True,
                 guarded: bool = True, site=None):
        """``trusting`` None: the judging phase alone (:func:`warm_up`); ``site``: a ``learn.site.SiteMemory``."""
        if not (robust.response_tracking and robust.env_cfg.beep) or (trusting and not trusting.env_cfg.beep):
            raise ValueError("a handover needs L2B-SARL planners, the robust one with response tracking "
                             "(e.g. the bundled l2b_sarl_beta0.2.pt)")
        if site is not None and trusting is None:
            raise ValueError("a site memory needs a trusting planner to hand a trusted site to")
        self.robust, self.trusting, self.site = robust, trusting, site
        self.answers, self.probe, self.guarded = check_answers(answers), bool(probe), bool(guarded)
        self.tracker, self.guard = robust.tracker, robust.guard
        if trusting is not None:  # it reads the shared tracker (guarded: its estimates and the unverified check)
            trusting.share_robot(robust)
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
        trusting = getattr(self.trusting, "meta", None) or {}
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
        if self.trusting is not None:  # a trusted site: as trained; within the episode: as ``guarded`` says
            self.trusting.response_tracking = self.guarded and self.verdict != "trusted"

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
        if self.probe and self.state == "judging" and not d.beep and len(humans):
            d = self._probe(d, robot, humans, ids)
        if record:
            self.tracker.record(robot, humans, ids, d.vx, d.vy, d.beep)
        return d

    def record(self, robot_state, humans, vx: float, vy: float, beep: bool, ids=None) -> None:
        """The command actually sent after ``decide(..., record=False)`` (:meth:`Planner.record`)."""
        self.robust.record(robot_state, humans, vx, vy, beep, ids)

    def _probe(self, d: Decision, robot: np.ndarray, humans: np.ndarray, ids) -> Decision:
        """The same velocity with a beep, when that beep would score a pedestrian not yet seen to respond (one it
        reaches with a push the tracker can measure, ``ResponseTracker.scored``)."""
        loud = with_beep(d.action)
        if loud is None:  # standing still: no beeping action
            return d
        _, observed = self.tracker.gains(ids)
        new = any(not observed[i] for i, *_ in self.tracker.scored(robot, humans, ids, d.vx, d.vy))
        return Decision(d.vx, d.vy, True, loud) if new else d


def model_file(name: str | Path) -> Path:
    """A model given as a path, or as the name of a file of ``l2b_nav/models`` (e.g. l2b_sarl_beta0.2.pt)."""
    path = Path(name)
    return path if path.is_file() or path.is_absolute() or len(path.parts) > 1 else MODELS_DIR / path


def judge(robust_model: str | Path, answers: int = 2) -> Handover:
    """The judging phase of :class:`Handover` with the robust model of a file, in the deployed setting (the
    freezing-robot guard and the goal tie-break of the policy node): the driver of :func:`warm_up`."""
    robust = load_planner(None, None, model_file(robust_model), stall_window=DEPLOYED_WINDOW,
                          goal_tiebreak=DEPLOYED_TIEBREAK)
    return Handover(robust, None, answers)


def warm_up(world, tracker, driver: Handover) -> bool:
    """Step ``world`` (a fresh ``sim.world.World``) with ``driver`` while it judges the crowd; True once it would
    hand over (the world is left at that observation, and ``tracker``, the learner's response tracker or None,
    continues the driver's), False if the episode ended or the crowd refuted first."""
    driver.reset()
    while not world.done:
        robot, humans, ids = world.robot_state(), world.human_states(), np.arange(world.crowd.n)
        state = driver.observe(robot, humans, world.time, ids)
        if state == "trusting" and tracker is not None:
            tracker.adopt(driver.tracker)
        if state != "judging":
            return state == "trusting"
        d = driver.act(robot, humans, world.time, ids)
        world.step(d.vx, d.vy, d.beep)
    return False
