"""``eval --loop robot``: the policy node's robot loop offline, with the observation older than the world.

Lockstep (every other table) decides once per world step on the exact state of that instant. Here, as on a robot:

- the world moves in :data:`SUBSTEPS` steps per ``time_step`` (0.05 s; crowd_sim's ``realtime`` mode with
  ``substeps:=5``), and its sensor reads the pedestrians and the odometry at every world step (0.25 s);
- a control tick every control period (``time_step``, the node's default ``control_rate`` of 4 Hz) decides on the
  reading taken ``latency`` seconds before it (rounded up to the substep): the first tick comes ``latency`` after
  the episode's start, and the robot stands until then;
- the tick decides through ``learn.robot_loop.RateLoop``, as the node's ``rate`` trigger does: pedestrians moved
  forward from their stamp to the tick, the planner with its guards (``--stall-window``, ``--goal-tiebreak``), the
  command bounded by the robot's acceleration limits over one period (the world's own, as the node states them);
- the command, and its beep, act from the tick until the next tick: between world steps.

With latency 0 and one substep this is lockstep, decision for decision. The world's counts are per substep:
``beep_frequency`` and ``discomfort_frequency`` are shares of the time, ``reactions`` are counted every 0.05 s.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..learn.robot_loop import RateLoop
from ..sim.config import EnvConfig
from ..sim.crowd_cost import crowd_delay
from ..sim.scenario import case_rng, circle_crossing
from ..sim.world import World
from .batched import batch_size, batchable, decide_by_count

SUBSTEPS = 5  # world steps per time_step in the robot loop (0.05 s at the paper's 0.25 s)
MAX_LATENCY = 1.0  # s: the node stops on an observation older than observation_timeout (1 s by default)
LOOPS = ("lockstep", "robot")


def check_latency(latency, flag: str = "--latency") -> float:
    """The latency [s] as a float in [0, :data:`MAX_LATENCY`]; ValueError (one line) otherwise."""
    try:
        value = float(latency)
    except (TypeError, ValueError):
        value = math.nan
    if not (math.isfinite(value) and 0.0 <= value <= MAX_LATENCY):
        raise ValueError(f"{flag} {latency!r} is invalid: expected seconds in [0, {MAX_LATENCY:g}] (e.g. 0.1 for a "
                         "robot's tracker and control loop)")
    return value


def lag_substeps(latency: float, substep: float) -> int:
    """Substeps from a reading to the tick that decides on it: the latency rounded up to the substep."""
    return max(0, math.ceil(latency / substep - 1e-9))


@dataclass
class _Seen:
    """One reading of the robot's sensors at ``stamp`` [ns]: the node's /humans (``states``, ``ids``) and /odom
    (``pos``, ``vel``, ``yaw``, ``omega``) of one instant."""
    stamp: int
    states: np.ndarray
    ids: np.ndarray | None
    pos: np.ndarray
    vel: np.ndarray
    yaw: float
    omega: float


@dataclass
class _Goal:
    xy: np.ndarray
    start: int = 0  # ns: the episode starts at world time 0


class _Run:
    """One episode: its world, its robot loop, its planner state, the readings not yet decided on."""

    def __init__(self, case: int, world: World, loop: RateLoop, robot):
        self.case, self.world, self.loop, self.robot = case, world, loop, robot
        self.goal = _Goal(world.robot_goal.copy())
        self.j = 0  # substeps done
        self.seen: dict[int, _Seen] = {}
        self.cmd, self.beep_left = (0.0, 0.0), 0  # before the first tick the robot stands

    def read(self, dt_ns: int) -> None:
        w = self.world
        humans, ids = w.observe()  # the world's people sensor (sense.sensor; ideal: every exact state, ids None)
        self.seen[self.j] = _Seen(self.j * dt_ns, humans, ids, w.robot_pos.copy(), w.robot_vel.copy(),
                                  w.robot_theta, w.robot_omega)


def world_config(env_cfg: EnvConfig, substeps: int = SUBSTEPS) -> EnvConfig:
    """The robot loop's world: ``env_cfg`` at ``time_step / substeps`` (crowd_sim realtime's ``substeps``)."""
    return env_cfg.replace(time_step=env_cfg.time_step / substeps) if substeps > 1 else env_cfg


def run_loop(planner, env_cfg: EnvConfig, cases: list[int], latency: float, stream: str = "test",
             crowd_cost: bool = False, substeps: int = SUBSTEPS, size: int | None = None,
             trace: dict | None = None) -> list[World]:
    """The episodes of ``cases`` (one density, ``env_cfg``) in the robot loop (see the module); the worlds in the
    order of ``cases``. A plain :class:`Planner` decides ``size`` episodes together (default
    ``eval.batched.batch_size``; the same decisions as one at a time), other decision makers one episode at a time.
    ``trace``: a dict that gets, per case, the list of its ticks (tick time [ns], command, beep)."""
    latency = check_latency(latency)
    m = int(substeps)
    if m < 1:
        raise ValueError(f"substeps={substeps!r} is invalid: expected an integer >= 1")
    world_cfg = world_config(env_cfg, m)
    dt_ns = round(world_cfg.time_step * 1e9)
    lag = lag_substeps(latency, world_cfg.time_step)
    together = batchable(planner)
    size = (size or batch_size(env_cfg.num_humans)) if together else 1
    period, r_b = env_cfg.time_step, planner.env_cfg.beep_range  # the node's control_rate default: 1 / time_step
    pending, active, done = list(reversed(cases)), [], {}
    while True:
        while pending and len(active) < size:  # new episodes start at a world step, in phase with the others
            k = pending.pop()
            world = World(world_cfg, circle_crossing(env_cfg, case_rng(stream, k)), measure_crowd=True)
            if not together:
                planner.reset()
            active.append(_Run(k, world, RateLoop(world_cfg, period, r_b), planner.new_robot() if together else None))
        if not active:
            return [done[k] for k in cases]
        for r in range(m):
            if r == 0:
                for run in active:
                    run.read(dt_ns)
            ticking = [run for run in active if run.j >= lag and (run.j - lag) % m == 0]
            if ticking:
                _tick(planner, ticking, together, dt_ns, lag, trace)
            for run in active:
                run.world.step(*run.cmd, run.beep_left > 0)
                run.beep_left = max(0, run.beep_left - 1)
                run.j += 1
                if run.world.done:
                    if crowd_cost:
                        run.world.metrics.crowd_delay = crowd_delay(run.world)
                    done[run.case] = run.world
            active = [run for run in active if not run.world.done]
            if not active:
                break


def _tick(planner, runs: list[_Run], together: bool, dt_ns: int, lag: int, trace: dict | None) -> None:
    """A control tick of every run in ``runs``: decide on the reading ``lag`` substeps old, as the node does."""
    inputs = []
    for run in runs:
        seen = run.seen.pop(run.j - lag)
        for old in [i for i in run.seen if i < run.j - lag]:
            del run.seen[old]
        inputs.append(run.loop.inputs(seen, seen, run.goal, run.j * dt_ns))
    if together:  # every reading is new at a tick (one reading per control period)
        decisions = decide_by_count(planner, [x.robot for x in inputs], [x.humans for x in inputs],
                                    [x.t for x in inputs], [run.robot for run in runs], [x.omega for x in inputs],
                                    [x.ids for x in inputs])
    else:
        decisions = [planner.decide(x.robot, x.humans, x.t, ids=x.ids, observe=x.observe,
                                    **({"omega": x.omega} if run.loop.unicycle else {}))
                     for x, run in zip(inputs, runs)]
    m = round(runs[0].loop.period * 1e9) // dt_ns  # substeps per control period
    for run, d in zip(runs, decisions):
        run.cmd = run.loop.command(d)
        run.loop.sent(run.cmd, run.j * dt_ns)
        run.beep_left = m if d.beep else 0  # a beep lasts one control period
        if trace is not None:
            trace.setdefault(run.case, []).append((run.j * dt_ns, run.cmd, bool(d.beep)))
