"""A robot that has worked at the site before the grid (``robustness --site-memory``).

The robot is the ``learn.site.site_handover`` of the evaluated L2B-SARL model (the robust one) and a beep-trusting
model, with a ``learn.site.SiteMemory``. :func:`calibrate` runs it on *validation* episodes of the world (from
``CALIBRATION_FIRST_CASE``, the densities in turn), each episode's observed pedestrians joining the site's memory,
until the site is trusted or distrusted (at most ``cap`` episodes), and then freezes the memory: the grid that
follows is decided with that verdict, every episode on its own, so it does not depend on the order of the cases
or on the number of worker processes.
"""
from __future__ import annotations

from pathlib import Path

from .runner import episode_env, run_case

#: the first validation case of a calibration (clear of the validation grids of docs/, cases 2000-2199)
CALIBRATION_FIRST_CASE = 3000
#: the most calibration episodes: a site still unknown after them is judged within each episode (probes)
CALIBRATION_CAP = 400


def site_robot(policy: str, beta, model, trusting: str | Path, site, world_set: dict | None = None,
               stall_window=None, goal_tiebreak=None):
    """The Handover of the evaluated model and ``trusting`` (a file, or the name of a bundled one) with the site's
    memory, in the world ``world_set`` (``eval.runner.episode_env`` reads it); a ValueError
    for a model that cannot hand over (SARL, no response tracking)."""
    from ..learn.handover import model_file
    from ..learn.planner import load_planner
    from ..learn.site import site_handover

    guards = {"stall_window": stall_window or 0.0, "goal_tiebreak": goal_tiebreak or 0.0}
    robust = load_planner(policy, beta, model, **guards)
    trust = load_planner(None, None, model_file(trusting), **guards)
    robot = site_handover(robust, trust, site)
    robot.world_set = dict(world_set or {})
    return robot


def calibrate(robot, site, densities: list[int], first_case: int = CALIBRATION_FIRST_CASE,
              cap: int = CALIBRATION_CAP) -> dict:
    """Validation episodes of ``robot`` (whose memory is ``site``) until the site has a verdict or ``cap``
    episodes ran; the memory is then frozen. Returns the site's summary and what the calibration cost: its
    outcomes, beeps and steps, and the pedestrian pairs overlapping, summed over its steps (the crowd's cost)."""
    import torch

    torch.set_num_threads(1)  # one robot, one episode at a time (as eval.runner's workers)
    outcomes, beeps, steps, overlaps = [], 0, 0, 0
    while site.verdict() == "unknown" and len(outcomes) < cap:
        k = len(outcomes)
        world = run_case(robot, episode_env(robot, densities[k % len(densities)]), first_case + k, "val")
        robot.reset()  # the episode's pedestrians join the site's memory
        outcomes.append(world.metrics.outcome)
        beeps, steps = beeps + world.metrics.beeps, steps + world.metrics.steps
        overlaps += world.metrics.human_overlaps
    site.frozen = True
    return {**site.summary(), "calibration_episodes": len(outcomes), "calibration_first_case": first_case,
            **{f"calibration_{o}": outcomes.count(o) for o in ("success", "collision", "timeout")},
            "calibration_beeps": beeps, "calibration_steps": steps, "calibration_human_overlaps": overlaps}


def check_calibration(stream: str, first_case: int, cases: int, calibration_first_case: int, cap: int) -> None:
    """A cap of at least one episode, and calibration cases that are not the grid's (one-line errors)."""
    if cap < 1:
        raise ValueError(f"--calibration-cap={cap} is invalid: expected an integer >= 1")
    if calibration_first_case < 0:
        raise ValueError(f"--calibration-first-case={calibration_first_case} is invalid: expected an integer >= 0")
    if stream == "val" and first_case < calibration_first_case + cap and calibration_first_case < first_case + cases:
        raise ValueError(f"--calibration-first-case={calibration_first_case} is invalid: its validation cases "
                         f"{calibration_first_case}..{calibration_first_case + cap - 1} overlap the grid's "
                         f"{first_case}..{first_case + cases - 1}; move one of them")
