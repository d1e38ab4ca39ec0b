"""Run policies on fixed cases, exactly as the ROS node decides: one episode at a time, or many together."""
from __future__ import annotations

import os
from concurrent.futures import ProcessPoolExecutor

from ..sim.config import EnvConfig
from ..sim.crowd_cost import crowd_delay
from ..sim.metrics import episode_dict
from ..sim.scenario import case_rng, circle_crossing
from ..sim.world import World
from .batched import batchable, run_batch


def run_case(planner, env_cfg: EnvConfig, case_index: int, stream: str = "test", record: bool = False,
             crowd_cost: bool = False):
    """One episode of ``case_index`` with ``planner.decide`` each step; returns the World.

    The world measures the crowd's cost every step (pedestrian overlaps, arrivals); ``crowd_cost``: also
    measure the crowd's delay (``sim.crowd_cost``) into ``world.metrics``."""
    world = World(env_cfg, circle_crossing(env_cfg, case_rng(stream, case_index)), record=record,
                  measure_crowd=True)
    if hasattr(planner, "reset"):
        planner.reset()  # a new episode: no pedestrian has been seen to respond to a beep
    turn = env_cfg.unicycle  # a unicycle's planner reads its current turn rate (angular_accel_max)
    while not world.done:
        extra = {"omega": world.robot_omega} if turn else {}
        humans, ids = world.observe()  # the ideal sensor: the world's state, ids None (``sense.sensor``)
        if ids is not None:
            extra["ids"] = ids
        d = planner.decide(world.robot_state(), humans, world.time, **extra)
        world.step(*d.command(env_cfg.kinematics), d.beep)
    if crowd_cost:
        world.metrics.crowd_delay = crowd_delay(world)
    return world


def episode_env(planner, num_humans: int) -> EnvConfig:
    """The evaluation world: the planner's own environment parameters at density N, with the
    world-only changes of ``planner.world_set`` (``eval --env-set reaction=... compliance=...``)."""
    return planner.env_cfg.replace(num_humans=num_humans, **getattr(planner, "world_set", {}))


# -- parallel exact evaluation ----------------------------------------------------------------
_WORKER = {}


def _init_worker(loader, loader_args):
    import torch

    torch.set_num_threads(1)
    _WORKER["planner"] = loader(*loader_args)


def _run_chunk(job):
    n, cases, stream, latency = job
    planner = _WORKER["planner"]
    cfg = episode_env(planner, n)
    if latency is not None:  # eval --loop robot: the policy node's robot loop (eval.robot_loop)
        from .robot_loop import run_loop

        extra = getattr(planner, "episode_extra", None)
        return n, [{**episode_dict(k, w.metrics), **(extra() if extra else {})}
                   for k, w in zip(cases, run_loop(planner, cfg, cases, latency, stream, True))]
    if batchable(planner):  # the same episodes, decided together (eval.batched)
        return n, [episode_dict(k, w.metrics) for k, w in zip(cases, run_batch(planner, cfg, cases, stream, True))]
    extra = getattr(planner, "episode_extra", None)  # what a decision maker adds to each episode's record
    return n, [{**episode_dict(k, run_case(planner, cfg, k, stream, crowd_cost=True).metrics),
                **(extra() if extra else {})} for k in cases]


def run_cases(loader, loader_args: tuple, densities: list[int], cases: list[int], stream: str = "test",
              workers: int | None = None, latency: float | None = None) -> dict[int, list[dict]]:
    """Exact episodes for every (N, case), spread over ``workers`` processes (default: all cores).

    ``loader(*loader_args)`` builds the planner inside each worker (models are not pickled); a planner with an
    ``episode_extra()`` method adds its dict to each episode's record (e.g. when a ``learn.handover`` handed over).
    Results do not depend on the number of workers: every episode is decided as on its own (a plain ``Planner``
    decides the episodes of a job together, ``eval.batched``, with the same decisions). ``latency`` [s]: run every
    episode in the policy node's robot loop instead, deciding on readings that old (``eval.robot_loop``).
    """
    workers = workers or os.cpu_count() or 1
    # one process: one job per N, so that the batched runner keeps its batch full
    chunk = len(cases) if workers == 1 else max(1, len(cases) // (4 * workers) + 1)
    jobs = [(n, cases[i:i + chunk], stream, latency) for n in densities for i in range(0, len(cases), chunk)]
    out: dict[int, list[dict]] = {n: [] for n in densities}
    if workers == 1:
        _init_worker(loader, loader_args)
        results = map(_run_chunk, jobs)
        for n, eps in results:
            out[n].extend(eps)
    else:
        with ProcessPoolExecutor(workers, initializer=_init_worker, initargs=(loader, loader_args)) as ex:
            for n, eps in ex.map(_run_chunk, jobs):
                out[n].extend(eps)
    for n in out:
        out[n].sort(key=lambda e: e["case"])
    return out
