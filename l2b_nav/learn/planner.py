"""The one-step-lookahead planner shared by training, evaluation and the ROS policy node.

value(a) = R(s, a) + gamma^(dt * v_pref) * V(s'_a)   (paper Eq. 2), s'_a from the crowd
predictor (``predictor.predict``); all actions of all environments in one forward pass. With
``beep_outcomes`` the states after both outcomes of the beeps join that pass: a decision and a batch
share one numeric path.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np
import torch

from .. import PACKAGE_DIR
from ..sim.actions import action_table
from ..sim.config import EnvConfig
from ..sim.reward import return_bound
from .features import HEADING_FIELDS, HUMAN_DIM, LAYOUTS, SELF_DIM, closest_only, feature_layout, rotate, to_tensors
from .network import ValueNetwork
from .predictor import crowd_velocities, predict, step_humans
from .progress import (
    DEPLOYED_TIEBREAK,
    DEPLOYED_WINDOW,
    ProgressGuard,
    check_tiebreak,
    check_window,
    free,
    goal_tiebreak,
)
from .response import MIN_PUSH, ResponseTracker, check_pooling, default_ids

FORMAT_VERSION = 1
MODELS_DIR = PACKAGE_DIR / "models"
POLICIES = ("sarl", "l2b_sarl")


class ModelError(RuntimeError):
    """A model file is missing, corrupt or does not match this code."""


@dataclass
class Decision:
    """One decision: (vx, vy) the robot's map-frame velocity over the step (a unicycle's chord velocity), the beep,
    the action index (-1: none), and (v, omega) the command a unicycle executes (``World.step(v, omega, beep)``);
    for a holonomic robot v = |(vx, vy)| and omega = 0 (it sends (vx, vy))."""
    vx: float
    vy: float
    beep: bool
    action: int
    v: float | None = None
    omega: float = 0.0

    def __post_init__(self) -> None:
        if self.v is None:
            self.v = math.hypot(self.vx, self.vy)

    def command(self, kinematics: str) -> tuple[float, float]:
        """(u0, u1) of ``World.step`` for a robot of this kinematics: (vx, vy) or (v, omega)."""
        return (self.v, self.omega) if kinematics == "unicycle" else (self.vx, self.vy)


def self_dim(cfg: EnvConfig) -> int:
    """The value network's self-feature count for this robot: unicycle models see the heading (learn.features)."""
    return SELF_DIM + len(HEADING_FIELDS) if cfg.unicycle else SELF_DIM


def pad_humans(humans_list: list[np.ndarray], n_max: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Stack per-environment (N_b, 5) arrays into (B, N_max, 5) with a validity mask (B, N_max)."""
    n_max = max([len(h) for h in humans_list] + [0]) if n_max is None else n_max
    out = np.zeros((len(humans_list), max(n_max, 1), 5))
    out[..., 4] = 0.3  # harmless radius for padding rows
    mask = np.zeros((len(humans_list), max(n_max, 1)), dtype=bool)
    for i, h in enumerate(humans_list):
        out[i, :len(h)] = h
        mask[i, :len(h)] = True
    return out, mask


def pad_humans_rows(values: np.ndarray, n_max: int, fill) -> np.ndarray:
    """One robot's per-pedestrian values (N,) as a (1, n_max) row padded with ``fill``."""
    out = np.full((1, n_max), fill, dtype=np.asarray(values).dtype if len(values) else type(fill))
    out[0, :len(values)] = values
    return out


def check_observation(robot_state: np.ndarray, humans: np.ndarray, t: float) -> None:
    """A decision's observation holds finite numbers only (a node never decides, nor learns, on NaN)."""
    if not (np.isfinite(robot_state).all() and np.isfinite(humans).all() and math.isfinite(t)):
        raise ValueError("observation contains NaN or infinite values")


def epsilon_greedy(scores: np.ndarray, epsilon: float = 0.0, rng: np.random.Generator | None = None) -> np.ndarray:
    """Best action per row of ``scores`` (B, A); with probability epsilon a uniform random one."""
    best = np.argmax(scores, axis=1)
    if epsilon > 0.0:
        rng = rng or np.random.default_rng()
        explore = rng.random(len(best)) < epsilon
        best = np.where(explore, rng.integers(0, scores.shape[1], len(best)), best)
    return best


def value_ceiling(d_goal, radius, t_next, cfg: EnvConfig, discount: float) -> np.ndarray:
    """Upper bound of V(s'): the return Eq. 5-7 still allow from s' at time t' (``sim.reward.return_bound``);
    t' past the time limit counts as t_lim. Used by the lookahead."""
    return return_bound(d_goal, np.minimum(t_next, cfg.t_lim), cfg, discount, radius=radius)


def bounded_value(v: np.ndarray, robot_next: np.ndarray, t_next: np.ndarray, cfg: EnvConfig,
                  discount: float) -> np.ndarray:
    """V(s') clipped to :func:`value_ceiling`; above it V keeps a slope of 1e-6, so that actions
    the clip would tie are still ranked by V."""
    d_goal = np.hypot(robot_next[..., 5] - robot_next[..., 0], robot_next[..., 6] - robot_next[..., 1])
    bound = value_ceiling(d_goal, robot_next[..., 4], t_next, cfg, discount)
    return np.where(v > bound, bound + 1e-6 * (v - bound), v)


@dataclass
class _Outcomes:
    """Beeps scored by their two outcomes (``Planner._outcome_states``): rows (bi, ai) of (B, A), the estimate
    p, and the value-call arguments (robot, humans, mask, response) of the states after each outcome (react, then
    ignore)."""
    bi: np.ndarray
    ai: np.ndarray
    p: np.ndarray
    rows: tuple

    def apply(self, v: np.ndarray, v_out: np.ndarray, t: np.ndarray, planner: Planner) -> None:
        """Replace V(s'_a) in ``v`` (B, A), in place, by p V(s'_react) + (1 - p) V(s'_ignore)."""
        if planner.value_bound:
            cfg = planner.env_cfg
            robot = np.concatenate([row[0] for row in self.rows])
            t_next = np.concatenate([t[self.bi]] * len(self.rows)) + cfg.time_step
            v_out = bounded_value(v_out, robot, t_next, cfg, planner.discount)
        react, ignore = v_out[:len(self.p)], v_out[len(self.p):]
        v[self.bi, self.ai] = self.p * react + (1.0 - self.p) * ignore


class _Observation(NamedTuple):
    """One robot's checked observation (:meth:`Planner._observe`): robot (1, 10), humans (N, 5), their padding
    h (1, N', 5) and mask (1, N'), the pedestrian ids and response gains (None without response tracking)."""
    robot: np.ndarray
    humans: np.ndarray
    h: np.ndarray
    m: np.ndarray
    ids: np.ndarray | None
    gain: np.ndarray | None
    verified: np.ndarray | None


def _stack_rows(*parts: tuple) -> tuple:
    """Concatenate value-call arguments (robot, humans, mask, response or None) along the batch axis."""
    response = None
    if parts[0][3] is not None:
        response = tuple(np.concatenate([part[3][k] for part in parts]) for k in range(2))
    return tuple(np.concatenate([part[k] for part in parts]) for k in range(3)) + (response,)


class Planner:
    """SARL / L2B-SARL decision maker around a :class:`ValueNetwork`."""

    def __init__(self, net: ValueNetwork, env_cfg: EnvConfig, gamma: float = 0.9, closest_only: bool = False,
                 bf16: bool = False, meta: dict | None = None,
                 value_bound: bool = False, response_tracking: bool = False, compliance_prior: float = 1.0,
                 response_pooling: float = 0.0, stall_window: float = 0.0, goal_tiebreak: float = 0.0,
                 beep_outcomes: bool = False):
        self.net = net.eval()
        self.gamma = gamma
        # per-pedestrian response estimate (learn.response): scales the predicted beep reaction and
        # never trusts a beep to clear the way before the pedestrian has been seen to respond
        self.response_tracking = bool(response_tracking)
        self._tracker = ResponseTracker(env_cfg, compliance_prior, pooling=response_pooling)
        self.env_cfg = env_cfg  # sets the action table and the discount too
        self.closest_only = closest_only
        self.value_bound = value_bound  # clip V(s') to the return Eq. 6 still allows at t' (sim.reward.return_bound)
        # V(s'_a) of a beep that reaches unverified pedestrians: the expectation over "they react" and "they do
        # not", each s' with the response features that outcome would show (:meth:`_outcome_states`)
        self.beep_outcomes = bool(beep_outcomes)
        self.bf16 = bf16
        self.meta = meta or {}
        # the freezing-robot guard of single-robot decisions (learn.progress); 0 = off, as in training
        self._guard = ProgressGuard(stall_window)
        self._tiebreak = check_tiebreak(goal_tiebreak)  # the goal tie-break in free space (learn.progress); 0 = off

    @property
    def env_cfg(self) -> EnvConfig:
        return self._env_cfg

    @env_cfg.setter
    def env_cfg(self, cfg: EnvConfig) -> None:
        """The action table (v_pref) and the discount gamma^(dt v_pref) follow every new config."""
        self._env_cfg = cfg
        self.actions = action_table(cfg.beep, cfg.v_pref, cfg.kinematics, cfg.omega_max)
        self.discount = self.gamma ** (cfg.time_step * cfg.v_pref)
        self._tracker.cfg = cfg

    @property
    def compliance_prior(self) -> float:
        """Assumed response of a pedestrian never beeped before (0..1); with response tracking only."""
        return self._tracker.prior

    @compliance_prior.setter
    def compliance_prior(self, value: float) -> None:
        value = float(value)
        if not 0.0 <= value <= 1.0:
            raise ValueError(f"compliance_prior={value!r} is invalid: expected a number in [0, 1]")
        self._tracker.prior = value

    @property
    def response_pooling(self) -> float:
        """Weight of the compliance prior in the crowd-wide estimate of unobserved pedestrians (0: off)."""
        return self._tracker.pooling

    @response_pooling.setter
    def response_pooling(self, value: float) -> None:
        check_pooling(value)
        self._tracker.pooling = float(value)

    @property
    def stall_window(self) -> float:
        """Seconds without progress towards the goal after which :meth:`decide` forces progress in a quiet scene
        (``learn.progress``); 0 = off."""
        return self._guard.window

    @stall_window.setter
    def stall_window(self, value: float) -> None:
        """A new window restarts the guard's progress history; setting the same one again keeps it."""
        value = check_window(value)
        if value != self._guard.window:
            self._guard.window = value
            self._guard.reset()

    @property
    def goal_tiebreak(self) -> float:
        """Value margin within which :meth:`decide` takes the action nearest the goal where nobody is near
        (``learn.progress``); 0 = off."""
        return self._tiebreak

    @goal_tiebreak.setter
    def goal_tiebreak(self, value: float) -> None:
        self._tiebreak = check_tiebreak(value)

    @property
    def tracker(self) -> ResponseTracker:
        """The response tracker of this planner's robot (``learn.response``)."""
        return self._tracker

    @property
    def guard(self) -> ProgressGuard:
        """The freezing-robot guard of this planner's robot (``learn.progress``)."""
        return self._guard

    def share_robot(self, other: Planner) -> None:
        """Decide for ``other``'s robot: its response tracker and freezing-robot guard from now on (two planners,
        one robot: ``learn.handover``)."""
        self._tracker, self._guard = other._tracker, other._guard

    def new_tracker(self) -> ResponseTracker:
        """An independent response tracker with this planner's settings (one per robot / world)."""
        return ResponseTracker(self.env_cfg, self.compliance_prior, pooling=self.response_pooling)

    def reset(self) -> None:
        """A new episode: forget every pedestrian's observed response to beeps, and the robot's progress."""
        self._tracker.reset()
        self._guard.reset()

    @property
    def policy(self) -> str:
        return "l2b_sarl" if self.env_cfg.beep else "sarl"

    @classmethod
    def from_meta(cls, net: ValueNetwork, meta: dict, bf16: bool = False) -> Planner:
        """The planner a model's metadata describes (older files lack the newer keys: their defaults)."""
        return cls(net, EnvConfig.from_dict(meta.get("env", {})), gamma=meta.get("gamma", 0.9),
                   closest_only=meta.get("closest_only", False), bf16=bf16, meta=meta,
                   value_bound=meta.get("value_bound", False),
                   response_tracking=meta.get("response_tracking", False),
                   compliance_prior=meta.get("compliance_prior", 1.0),
                   response_pooling=meta.get("response_pooling", 0.0),
                   beep_outcomes=meta.get("beep_outcomes", False))

    @classmethod
    def untrained(cls, policy: str = "l2b_sarl", env_cfg: EnvConfig | None = None, seed: int = 0) -> Planner:
        _check_policy(policy)
        torch.manual_seed(seed)
        cfg = (env_cfg or EnvConfig()).replace(beep=policy == "l2b_sarl")
        return cls(ValueNetwork(self_dim=self_dim(cfg)), cfg, meta={"policy": policy, "untrained": True})

    @property
    def response_feature(self) -> bool:
        """The value network sees the response estimate of every pedestrian (learn.features)."""
        return getattr(self.net, "human_dim", HUMAN_DIM) > HUMAN_DIM

    @property
    def heading_feature(self) -> bool:
        """The value network sees the robot's heading (unicycle models, learn.features)."""
        return getattr(self.net, "self_dim", SELF_DIM) > SELF_DIM

    def default_response(self, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Response features of pedestrians nobody has beeped yet: (prior, not observed)."""
        return np.full(mask.shape, self.compliance_prior), np.zeros(mask.shape, dtype=bool)

    # -- values ---------------------------------------------------------------------------
    def value(self, robot: np.ndarray, humans: np.ndarray, mask: np.ndarray,
              response: tuple[np.ndarray, np.ndarray] | None = None, segments: list[int] | None = None
              ) -> torch.Tensor:
        """V of joint states: robot (B, 10), humans (B, N, 5), mask (B, N); ``response`` = (estimate,
        observed) (B, N) for networks with the response features (default: nobody beeped yet); ``segments``:
        the states are groups of these sizes, each valued bit for bit as in its own pass (``ValueNetwork``)."""
        if self.response_feature:
            response = self.default_response(mask) if response is None else response
        else:
            response = None
        self_f, human_f = rotate(robot, humans, response, self.heading_feature)
        if self.closest_only:
            mask = closest_only(human_f, mask)
        s, h, m = to_tensors(self_f, human_f, mask)
        if mask.all() and isinstance(self.net, ValueNetwork):  # every row a real human: no masking, same bits
            m = None  # (other value modules keep the (self, human, mask) contract)
        with torch.inference_mode():
            if segments is not None:  # batched exact evaluation (float32 only: ``eval.batched``)
                return self.net(s, h, m, segments)
            if not self.bf16:  # no autocast context at all (even disabled, entering one costs ~4 us)
                return self.net(s, h, m)
            with torch.autocast("cpu", dtype=torch.bfloat16):
                return self.net(s, h, m).float()

    def scores(self, robot: np.ndarray, humans: np.ndarray, mask: np.ndarray, t: np.ndarray,
               gain: np.ndarray | None = None, verified: np.ndarray | None = None,
               omega: np.ndarray | None = None) -> np.ndarray:
        """Lookahead value of every action, (B, A); ``gain``/``verified`` (B, N) from response trackers;
        ``omega`` (B,) a unicycle's current turn rates (read with angular_accel_max only; default 0).

        A deployed robot is never stopped at the time limit: past its last step (t_lim - dt) it
        plans as at that step, so the goal reward and the value bound stop falling (a no-op in
        the simulator, whose episodes end at t_lim)."""
        return self._lookahead(robot, humans, mask, t, gain, verified, omega=omega)[0]

    def _lookahead(self, robot, humans, mask, t, gain=None, verified=None, segmented: bool = False, omega=None):
        """(:meth:`scores`, the predictor's :class:`~.predictor.Lookahead`); ``segmented``: every robot's scores
        bit for bit those of its own B = 1 call (:meth:`decide_all`)."""
        t = np.minimum(np.asarray(t, dtype=float), self.env_cfg.t_lim - self.env_cfg.time_step)
        look = predict(self.env_cfg, self.actions, robot, humans, mask, t, gain, verified, omega)
        b, a = look.reward.shape
        n = humans.shape[1]
        response = None
        if self.response_feature:  # s'_a keeps the current estimates (the next observation updates them)
            g, ver = self.default_response(mask) if gain is None else (gain, verified)
            response = tuple(np.broadcast_to(x[:, None, :], (b, a, n)).reshape(b * a, n) for x in (g, ver))
        rows = (look.robot.reshape(b * a, 10), look.humans.reshape(b * a, n, 5),
                np.broadcast_to(mask[:, None, :], (b, a, n)).reshape(b * a, n), response)
        outcomes = None
        if self.beep_outcomes and gain is not None and verified is not None:
            outcomes = self._outcome_states(look, robot, humans, mask, gain, verified)
        if outcomes is None:
            v, v_out = self._values(rows, np.repeat(np.arange(b), a) if segmented else None).reshape(b, a), None
        else:  # V of every s'_a and of both outcomes of its beeps in one forward pass
            owner = np.concatenate([np.repeat(np.arange(b), a), outcomes.bi, outcomes.bi]) if segmented else None
            v = self._values(_stack_rows(rows, *outcomes.rows), owner)
            v, v_out = v[:b * a].reshape(b, a), v[b * a:]
        if self.value_bound:
            v = bounded_value(v, look.robot, t[:, None] + self.env_cfg.time_step, self.env_cfg, self.discount)
        if outcomes is not None:
            outcomes.apply(v, v_out, t, self)
        return look.reward + np.where(look.terminal, 0.0, self.discount * v), look

    def _values(self, rows: tuple, owner: np.ndarray | None) -> np.ndarray:
        """V of the value-call arguments ``rows``; with ``owner`` (the robot of each row) in one pass whose rows
        are grouped robot by robot in the order of that robot's own call, each group valued as in that call."""
        if owner is None:
            return self.value(*rows).numpy()
        order = np.argsort(owner, kind="stable")
        response = None if rows[3] is None else tuple(x[order] for x in rows[3])
        v = np.empty(len(order), dtype=np.float32)
        v[order] = self.value(*(x[order] for x in rows[:3]), response,
                              segments=np.bincount(owner).tolist()).numpy()
        return v

    def _outcome_states(self, look, robot, humans, mask, gain, verified) -> _Outcomes | None:
        """The beeps whose V(s'_a) is p V(s'_react) + (1 - p) V(s'_ignore), and those two states (None: no such
        beep). A beep is scored so when it reaches unverified pedestrians: p is their response estimate (the
        crowd's, with pooling), s'_react has them pushed with the full reaction and observed to respond, s'_ignore
        has them walk on and observed not to. The beep's value so includes what it reveals; both outcomes are
        the same for everyone else; with pooling, the pedestrians not reached get the crowd estimate that
        outcome would leave. Approximations: the pedestrians reached react or ignore together, and the
        crowd's observations so far are counted as its verified pedestrians. R(s, a) keeps
        the step's collision check, which never trusts an unverified pedestrian (``predictor.predict``)."""
        unverified = ~verified & mask
        if not unverified.any() or look.reach is None:
            return None
        cfg, beeping = self.env_cfg, np.flatnonzero(self.actions[:, 2] > 0.5)
        reach_mask, d, unit = look.reach
        reach = (reach_mask[:, beeping], d, unit)  # the beep's geometry, computed once by predict
        # the pedestrians' velocities in the two outcomes (only the unverified differ; R(s, a) is look's)
        vel = [crowd_velocities(cfg, self.actions[beeping], robot, humans, np.where(unverified, r, gain), reach)
               for r in (1.0, 0.0)]
        reached = np.hypot(*np.moveaxis(vel[0] - vel[1], -1, 0)) > 0.5 * MIN_PUSH  # (B, Ab, N): pushed by the beep
        flat = np.flatnonzero(reached.any(axis=-1))  # flat (b, a') with someone to learn about
        if not len(flat):
            return None
        bi, ai = np.unravel_index(flat, reached.shape[:2])
        hit = reached[bi, ai]  # (R, N)
        k0, pool = self._tracker.pseudo_count, self._tracker.pooling
        g, unv = gain[bi], unverified[bi]
        m = hit.sum(-1)  # (R,) pedestrians the beep would score
        p = np.where(hit, g, 0.0).sum(-1) / m  # their estimate: the crowd prior (unobserved)
        # with pooling, the crowd prior after the beep: observations so far ~ the verified pedestrians
        weight = pool + (verified[bi] & mask[bi]).sum(-1)
        observed = verified[bi] | hit
        robot_next = look.robot[bi, beeping[ai]]  # the robot moves alike in both outcomes
        rows = []
        for h_vel, r in zip(vel, (1.0, 0.0)):
            crowd = (p * weight + r * m) / (weight + m) if pool > 0.0 else p
            est = np.where(unv, crowd[:, None], g)
            est = np.where(hit, (k0 * est + r) / (k0 + 1.0), est)
            resp = (est, observed) if self.response_feature else None
            rows.append((robot_next, step_humans(humans[bi], h_vel[bi, ai], cfg.time_step), mask[bi], resp))
        return _Outcomes(bi, beeping[ai], p, tuple(rows))

    def act_batch(self, robot, humans, mask, t, epsilon: float = 0.0, rng: np.random.Generator | None = None,
                  gain: np.ndarray | None = None, verified: np.ndarray | None = None, omega: np.ndarray | None = None):
        """Greedy (or epsilon-greedy, training only) action index per environment."""
        return epsilon_greedy(self.scores(robot, humans, mask, t, gain, verified, omega), epsilon, rng)

    def decide(self, robot_state: np.ndarray, humans: np.ndarray, t: float = 0.0, ids=None, observe: bool = True,
               record: bool = True, omega: float = 0.0) -> Decision:
        """One decision for one robot: robot_state (10,), humans (N, 5) with N >= 0; ``ids`` (N,)
        pedestrian ids for response tracking (default: row indices). Call :meth:`reset` at the start
        of every episode. ``observe=False``: ``humans`` is no new observation (a controller deciding
        faster than its detector), so it scores no response; ``record=False``: the caller sends another
        beep than the one decided and reports it with :meth:`record`. With both False the planner's
        state is left as it was (the policy node's ``prewarm`` relies on it). ``omega``: a unicycle's current turn
        rate [rad/s] (``World.robot_omega``, odometry's angular.z), read with angular_accel_max > 0 only."""
        obs = self._observe(robot_state, humans, t, ids, observe, self._tracker, self._guard)
        scores, look = self._lookahead(obs.robot, obs.h, obs.m, np.array([t]), obs.gain, obs.verified,
                                       omega=np.array([float(omega)]))
        return self._decision(obs, scores[0], look, 0, self._tracker, self._guard, record)

    def decide_all(self, robot_states: list, humans: list, t: list, robots: list[tuple],
                   omega: list | None = None, ids: list | None = None) -> list[Decision]:
        """:meth:`decide` for several robots at once, each with its own (tracker, guard) of ``robots`` (from
        :meth:`new_robot`), all with the same number of pedestrians: every robot's decision is the one
        :meth:`decide` takes with that tracker and guard (the same bits), and all lookaheads share one forward
        pass. ``ids``: each robot's pedestrian ids (as :meth:`decide`'s; default: row indices)."""
        ids = ids if ids is not None else [None] * len(robots)
        obs = [self._observe(r, h, ti, i, True, *robot)
               for r, h, ti, i, robot in zip(robot_states, humans, t, ids, robots)]
        gain = None if obs[0].gain is None else np.concatenate([o.gain for o in obs])
        verified = None if gain is None else np.concatenate([o.verified for o in obs])
        scores, look = self._lookahead(np.concatenate([o.robot for o in obs]), np.concatenate([o.h for o in obs]),
                                       np.concatenate([o.m for o in obs]), np.array(t, dtype=float), gain, verified,
                                       segmented=True, omega=None if omega is None else np.asarray(omega, float))
        return [self._decision(o, scores[i], look, i, *robot, True) for i, (o, robot) in enumerate(zip(obs, robots))]

    def new_robot(self) -> tuple[ResponseTracker, ProgressGuard]:
        """A fresh (response tracker, freezing-robot guard) with this planner's settings: one robot's episode for
        :meth:`decide_all`."""
        g = self._guard
        return self.new_tracker(), ProgressGuard(g.window, g.progress, g.release, g.quiet_radius, g.quiet_speed)

    def _observe(self, robot_state, humans, t, ids, observe: bool, tracker: ResponseTracker,
                 guard: ProgressGuard) -> _Observation:
        """A decision's first half for one robot: check and pad the observation, let ``tracker`` score the
        responses to the last beep and ``guard`` note the distance to the goal (``observe``); the gains."""
        robot_state = np.asarray(robot_state, dtype=float).reshape(1, 10)
        humans = np.asarray(humans, dtype=float).reshape(-1, 5)
        check_observation(robot_state, humans, t)
        h, m = pad_humans([humans])
        gain = verified = None
        if self.response_tracking and self.env_cfg.beep:
            ids = default_ids(humans, ids)
            if observe:
                tracker.observe(humans, ids)
            g, ver = tracker.gains(ids)
            gain, verified = pad_humans_rows(g, h.shape[1], 1.0), pad_humans_rows(ver, h.shape[1], True)
        if observe and guard.window > 0.0:
            robot = robot_state[0]
            guard.observe(t, math.hypot(robot[5] - robot[0], robot[6] - robot[1]))
        return _Observation(robot_state, humans, h, m, ids, gain, verified)

    def _decision(self, obs: _Observation, scores: np.ndarray, look, i: int, tracker: ResponseTracker,
                  guard: ProgressGuard, record: bool) -> Decision:
        """A decision's second half for robot ``i`` of ``look``: its action from its ``scores`` (A,)
        (:meth:`_choose`), whom its beep reached noted by ``tracker`` (``record``)."""
        k = self._choose(obs.robot[0], obs.humans, scores, look.robot[i], look.collided[i], guard)
        beep = bool(self.actions[k, 2] > 0.5)
        vx, vy = (float(x) for x in look.velocity[i, k])
        if obs.gain is not None and record:
            tracker.record(obs.robot[0], obs.humans, obs.ids, vx, vy, beep)
        if self.env_cfg.unicycle:
            v, w = (float(x) for x in look.command[i, k])
            return Decision(vx, vy, beep, k, v, w)
        return Decision(vx, vy, beep, k)

    def _choose(self, robot, humans, scores, next_robot, collided, guard: ProgressGuard) -> int:
        """The greedy action, or with the freezing-robot guard engaged in a quiet scene the best-scored one that
        makes progress towards the goal without a predicted collision; with the goal tie-break on and nobody near,
        the one of these nearest the goal among those within its margin of the best (``learn.progress``)."""
        allowed = guard.allowed(robot, humans, next_robot, collided) if guard.engaged else None
        if allowed is None and self._tiebreak <= 0.0:
            return int(np.argmax(scores))
        candidates = np.arange(scores.size) if allowed is None else np.flatnonzero(allowed)
        if self._tiebreak > 0.0 and free(robot, humans):
            return goal_tiebreak(candidates, scores, next_robot, self._tiebreak)
        return int(candidates[np.argmax(scores[candidates])])

    def record(self, robot_state: np.ndarray, humans: np.ndarray, vx: float, vy: float, beep: bool, ids=None) -> None:
        """The command actually sent after ``decide(..., record=False)``: whom its beep reached."""
        if self.response_tracking and self.env_cfg.beep:
            humans = np.asarray(humans, dtype=float).reshape(-1, 5)
            self._tracker.record(np.asarray(robot_state, dtype=float).reshape(10), humans,
                                 default_ids(humans, ids), float(vx), float(vy), bool(beep))

    # -- files ----------------------------------------------------------------------------
    def save(self, path: str | Path, meta: dict | None = None) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        meta = {**self.meta, **(meta or {})}
        meta.update(self.file_signature())
        text = json.dumps(meta, indent=2, default=_jsonable)
        torch.save({"state_dict": self.net.state_dict(), "meta_json": text}, path)
        path.with_suffix(".json").write_text(text + "\n")
        self.meta = json.loads(text)
        return path

    def file_signature(self) -> dict:
        return {"format_version": FORMAT_VERSION, "policy": self.policy, "num_actions": len(self.actions),
                "feature_layout": feature_layout(self.response_feature, self.heading_feature),
                "network": self.net.sizes, "env": self.env_cfg.to_dict(),
                "gamma": self.gamma, "closest_only": self.closest_only,
                "value_bound": self.value_bound, "response_tracking": self.response_tracking,
                "compliance_prior": self.compliance_prior, "response_pooling": self.response_pooling,
                "beep_outcomes": self.beep_outcomes}


def _jsonable(x):
    """numpy scalars and paths in metadata -> JSON."""
    if isinstance(x, np.generic):
        return x.item()
    return str(x)


def _check_policy(policy: str) -> None:
    if policy not in POLICIES:
        raise ValueError(f"policy={policy!r} is invalid: expected one of {list(POLICIES)}")


def bundled_model_path(policy: str, beta: float | None = None, kinematics: str = "holonomic") -> Path:
    """Bundled weights by name: sarl.pt, l2b_sarl_beta<beta>.pt; unicycle: sarl_unicycle.pt,
    l2b_sarl_beta<beta>_unicycle.pt."""
    _check_policy(policy)
    _check_kinematics(kinematics)
    tail = "_unicycle" if kinematics == "unicycle" else ""
    if policy == "sarl":
        return MODELS_DIR / f"sarl{tail}.pt"
    beta = 0.2 if beta is None else float(beta)
    return MODELS_DIR / f"l2b_sarl_beta{beta:g}{tail}.pt"


def _check_kinematics(kinematics: str) -> None:
    from ..sim.config import KINEMATICS
    if kinematics not in KINEMATICS:
        raise ValueError(f"kinematics={kinematics!r} is invalid: expected one of {list(KINEMATICS)}")


def train_command(policy: str, beta: float | None, path: Path | None = None, kinematics: str = "holonomic") -> str:
    """The command that makes a model; for a bundled name, also where to copy the result."""
    beta_arg = f" --beta {beta:g}" if policy == "l2b_sarl" and beta is not None else ""
    tail = "_unicycle" if kinematics == "unicycle" else ""
    run = f"runs/{policy}" + (f"_beta{beta:g}" if beta_arg else "") + tail
    config = " --config config/train_unicycle.yaml" if tail else ""
    cmd = f"python -m l2b_nav train{config} --policy {policy}{beta_arg} --out {run}"
    if path is not None:
        cmd += f", then copy {run}/model.pt and model.json to {path} and {path.with_suffix('.json')}"
    return cmd


def load_planner(policy: str | None = "l2b_sarl", beta: float | None = 0.2, model_path: str | Path | None = None,
                 num_threads: int | None = None, bf16: bool = False, stall_window: float = DEPLOYED_WINDOW,
                 goal_tiebreak: float = DEPLOYED_TIEBREAK, kinematics: str = "holonomic") -> Planner:
    """Load a bundled model by (policy, beta) or a file; checks it matches this code. The planner is the robot
    the policy node deploys: ``stall_window``, the freezing-robot guard of :meth:`Planner.decide`, and
    ``goal_tiebreak``, its goal tie-break (``learn.progress``), default to the node's values; 0 turns each off."""
    check_window(stall_window)
    check_tiebreak(goal_tiebreak)
    if num_threads is not None:
        if int(num_threads) < 1:
            raise ValueError(f"num_threads={num_threads} is invalid: expected an integer >= 1")
        torch.set_num_threads(int(num_threads))
    if model_path is None:
        path = bundled_model_path(policy or "l2b_sarl", beta, kinematics)
    else:
        path = Path(model_path)
        if path.is_dir():
            path = path / "model.pt"
    how = train_command(policy or "l2b_sarl", beta, path if model_path is None else None, kinematics)
    if not path.is_file():
        raise ModelError(f"model file {path} does not exist; make it with: {how}")
    try:
        blob = torch.load(path, map_location="cpu", weights_only=True)
        meta, state = json.loads(blob["meta_json"]), blob["state_dict"]
    except Exception as exc:  # noqa: BLE001 - any failure to read means a corrupt file
        raise ModelError(f"model file {path} is corrupt or not an l2b_nav model ({exc.__class__.__name__}); "
                         f"re-create it with: {how}") from None
    problems = []
    if meta.get("format_version") != FORMAT_VERSION:
        problems.append(f"format_version {meta.get('format_version')} != {FORMAT_VERSION}")
    if meta.get("feature_layout") not in LAYOUTS:
        problems.append("feature layout differs from this code")
    elif LAYOUTS[meta["feature_layout"]] != (meta.get("network", {}).get("self_dim", SELF_DIM),
                                             meta.get("network", {}).get("human_dim", HUMAN_DIM)):
        problems.append("feature layout and network input size disagree")
    if policy is not None and meta.get("policy") != policy:
        problems.append(f"policy {meta.get('policy')!r} != requested {policy!r}")
    if meta.get("predict_beep", True) is not True:
        problems.append("trained with predict_beep=false, an ablation this code no longer has")
    env_cfg = EnvConfig.from_dict(meta.get("env", {}))
    if meta.get("num_actions") != len(action_table(env_cfg.beep, kinematics=env_cfg.kinematics)):
        problems.append(f"action set size {meta.get('num_actions')} does not match beep={env_cfg.beep}, "
                        f"kinematics={env_cfg.kinematics}")
    if env_cfg.unicycle != (meta.get("network", {}).get("self_dim", SELF_DIM) > SELF_DIM):
        problems.append(f"kinematics={env_cfg.kinematics} but the network {'lacks' if env_cfg.unicycle else 'has'} "
                        "the heading features")
    if problems:
        raise ModelError(f"model file {path} does not match this code: {'; '.join(problems)}; "
                         f"re-train with: {how}")
    net = ValueNetwork(**meta["network"])
    try:
        net.load_state_dict(state)
    except Exception as exc:  # noqa: BLE001
        raise ModelError(f"model file {path} has weights that do not fit the network ({exc}); "
                         f"re-train with: {how}") from None
    planner = Planner.from_meta(net, meta, bf16=bf16)
    planner.stall_window = stall_window
    planner.goal_tiebreak = goal_tiebreak
    return planner
