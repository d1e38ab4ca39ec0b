"""Which clock the policy node runs on, which trigger decides, and which input stamps are new (no ROS in here).

- ``use_sim_time`` not set by the user: the node follows ``/clock`` while a publisher of it exists
  (:class:`ClockFollower`): on simulated time as soon as one appears, back on wall time after
  :data:`CLOCK_GONE_CHECKS` checks in a row without one.
- ``trigger`` ``auto``: ``stamp`` on simulated time (crowd_sim pairs /humans and /odom by stamp), else ``rate``
  (:func:`resolve_trigger`).
- An input's stamp is ``new``, ``old`` (already answered, or not newer than the latest of its topic) or
  ``restart`` (far behind: the source restarted; :func:`stamp_order`).
"""
from __future__ import annotations

CLOCK_CHECK_S = 0.5  # steady clock: how often the node looks for a /clock publisher (use_sim_time not set)
CLOCK_GONE_CHECKS = 2  # consecutive checks without a /clock publisher before going back to wall time

FOLLOWING = ("a /clock publisher appeared: following /clock (use_sim_time true, trigger {trigger}); run with "
             "-p use_sim_time:=false to stay on wall time")
LEFT = "no /clock publisher any more: back on wall time (use_sim_time false, trigger {trigger})"


def resolve_trigger(trigger: str, sim_time: bool) -> str:
    """``stamp`` or ``rate``: the parameter's value, ``auto`` resolved by the clock."""
    if trigger != "auto":
        return trigger
    return "stamp" if sim_time else "rate"


class ClockFollower:
    """``use_sim_time`` set by the user (``explicit``): never touched. Else it follows the /clock publishers."""

    def __init__(self, explicit: bool):
        self.explicit = bool(explicit)
        self.gone = 0  # consecutive checks without a /clock publisher while on simulated time

    def wants_check(self, sim_time: bool) -> bool:
        """Check before deciding on an input: on wall time, a /clock that appeared must be followed first."""
        return not self.explicit and not sim_time

    def check(self, has_clock: bool, sim_time: bool, now_check: bool = False) -> bool | None:
        """The ``use_sim_time`` to switch to, or None to stay. ``now_check``: an extra check on an input's arrival,
        which may switch to simulated time but never back (only the periodic checks count a /clock gone)."""
        if self.explicit:
            return None
        if has_clock and not sim_time:
            self.gone = 0
            return True
        if not has_clock and sim_time and not now_check:
            self.gone += 1
            if self.gone >= CLOCK_GONE_CHECKS:
                self.gone = 0
                return False
            return None
        if has_clock:
            self.gone = 0
        return None

    @staticmethod
    def message(on: bool, trigger: str) -> str:
        """The log line of a switch to simulated time (``on``) or back to wall time."""
        return (FOLLOWING if on else LEFT).format(trigger=trigger)

    def describe(self, sim_time: bool) -> str:
        """The start-up log's ``clock:`` part."""
        if not self.explicit:
            return "wall time, following /clock when a publisher of it appears"
        return f"{'simulated' if sim_time else 'wall'} time (use_sim_time:={'true' if sim_time else 'false'} given)"


def stamp_order(stamp: int, trigger: str, answered_ns: int, latest_ns: int | None, limit_s: float) -> str:
    """``new``, ``old`` or ``restart`` for an input stamped ``stamp`` [ns].

    With the stamp trigger it is compared with the latest stamp answered (``answered_ns``), with the rate trigger
    with the latest input of its topic (``latest_ns``, None: none yet, so it is new). A stamp not newer is old,
    unless it lies more than ``limit_s`` (``observation_timeout``) behind: a restarted source, start over."""
    if trigger == "stamp":
        ref = answered_ns
    elif latest_ns is None:
        return "new"
    else:
        ref = latest_ns
    if stamp > ref:
        return "new"
    return "restart" if ref - stamp > limit_s * 1e9 else "old"
