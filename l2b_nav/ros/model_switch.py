"""Loading the policy node's planner, and switching it live when ``policy``, ``beta`` or ``model_path`` change
(no ROS in here).

A change is validated by loading the model it names (:meth:`ModelSwitch.validate`): a model that cannot be
loaded, or a ``beta`` that cannot pick a bundled model because ``model_path`` is set, refuses the change with
one line saying why, and the old model stays. An accepted change hands the loaded planner over
(:meth:`ModelSwitch.take`), which the node installs between two decisions (:func:`prepare`: the freezing-robot
guard and the goal tie-break of the parameters, a warm-up). The planner's own settings (its model's metadata:
compliance prior, response pooling, beep outcomes) are always used. With ``site_memory`` every planner goes
behind the site's robot (:class:`l2b_nav.ros.site_keeper.SiteKeeper`), the site's memory kept across switches.
"""
from __future__ import annotations

import gc
from collections.abc import Callable
from typing import Any

import numpy as np

MODEL_PARAMS = ("policy", "beta", "model_path")
GUARDS = ("stall_window", "goal_tiebreak")
WARM_UP_DECISIONS = 3


def one_line(exc: Exception) -> str:
    text = str(exc).strip().splitlines()
    return text[0] if text else exc.__class__.__name__


def model_key(p: dict) -> tuple:
    return tuple(p[k] for k in MODEL_PARAMS)


def load_bundled_or_file(p: dict):
    """The planner of ``policy`` / ``beta`` / ``kinematics`` (a bundled model) or ``model_path`` (a file)."""
    from l2b_nav.learn.planner import load_planner

    return load_planner(policy=p["policy"], beta=p["beta"], model_path=p["model_path"] or None,
                        num_threads=p["num_threads"], kinematics=p.get("kinematics", "holonomic"))


class ModelSwitch:
    """Loads the planner the parameters name: ``loader(p)`` (default: :func:`load_bundled_or_file`), checked by
    ``check`` (the model covers the node's robot), then, with a ``site`` keeper, the site's robot around it."""

    def __init__(self, site=None, loader: Callable[[dict], Any] = load_bundled_or_file,
                 check: Callable[[Any], None] | None = None):
        self.site = site
        self.loader = loader
        self.check = check  # raises (one line) when the loaded model does not cover the node's robot
        self._pending: tuple[tuple, Any] | None = None  # (model key, planner) of the change being validated

    def load(self, p: dict):
        planner = self.loader(p)
        if self.check is not None:
            self.check(planner)
        if self.site is not None:
            planner = self.site.robot(planner, f"policy={p['policy']!r} model_path={p['model_path']!r}")
        return planner

    def validate(self, current: dict, changes: dict) -> str | None:
        """``changes`` (name -> value, each already checked) to the parameters ``current``: None to accept, else the
        reason to refuse. A change of the model loads it now; the loaded planner waits for :meth:`take`."""
        self._pending = None
        new = {**current, **changes}
        key = model_key(new)
        if key == model_key(current):
            return None
        if new["model_path"] and "beta" in changes and "model_path" not in changes:
            return (f"beta={new['beta']!r} picks a bundled model, but model_path={new['model_path']!r} is set: set "
                    "model_path to '' as well")
        try:
            planner = self.load(new)
        except Exception as exc:  # noqa: BLE001 - a failed load keeps the old model and says why
            return f"model not switched: {one_line(exc)}"
        self._pending = (key, planner)
        return None

    def take(self, p: dict):
        """Once the change is applied (the parameters now ``p``): the planner validated for it, or None (no switch)."""
        pending, self._pending = self._pending, None
        if pending is None or pending[0] != model_key(p):
            return None
        return pending[1]


def apply_guards(planner, p: dict) -> None:
    """The freezing-robot guard and the goal tie-break of the parameters (``learn.progress``; only a changed window
    restarts the guard's history); a planner without them, e.g. a test double, is left as it is."""
    for name in GUARDS:
        if hasattr(planner, name):
            setattr(planner, name, float(p[name]))


def warm_up(planner) -> str | None:
    """A few throw-away decisions (torch's first calls are slow) so that the first real one is on time; returns
    the reason if they failed (reported again, and handled, on the first real decision). A site's robot forgets
    them (no goal of the site). Then the long-lived objects go out of the garbage collector's way."""
    cfg = planner.env_cfg
    robot = np.array([0.0, -4.0, 0.0, 0.0, cfg.robot_radius, 0.0, 4.0, cfg.v_pref, 0.0, cfg.beep_range])
    humans = np.array([[1.0, 0.0, 0.0, 0.0, cfg.human_radius]] * 5)
    failed = None
    try:
        for _ in range(WARM_UP_DECISIONS):
            planner.decide(robot, humans, 0.0)
    except Exception as exc:  # noqa: BLE001
        failed = f"planner warm-up failed: {exc}"
    discard = getattr(planner, "discard_episode", None)
    if callable(discard):
        discard()
    gc.collect()
    gc.freeze()  # fewer collector pauses while deciding
    return failed


def describe(planner, p: dict) -> str:
    """The model part of the node's log lines."""
    meta = getattr(planner, "meta", {}) or {}
    cfg = planner.env_cfg
    return (f"policy={meta.get('policy', p['policy'])} beta={meta.get('beta', p['beta'])} v_pref={cfg.v_pref} "
            f"r_b={cfg.beep_range} actions={len(getattr(planner, 'actions', []))} "
            f"model={p['model_path'] or 'bundled'}")
