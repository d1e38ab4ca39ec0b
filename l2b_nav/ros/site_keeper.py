"""``site_memory`` of the policy node: the site's memory across goals, model switches and restarts (no ROS in here).

With ``site_memory`` the node decides with the robot of :func:`l2b_nav.learn.site.site_handover`: the loaded
(robust) model and the bundled beep-trusting model (:data:`l2b_nav.learn.handover.TRUSTING_MODEL`) behind one
``learn.handover.Handover`` with the site's ``learn.site.SiteMemory`` at its fixed settings (trust
:data:`~l2b_nav.learn.site.SITE_TRUST`, window :data:`~l2b_nav.learn.site.SITE_WINDOW`, no probing beeps).
:class:`SiteKeeper` holds that memory for the node's whole life: a model switch builds a new robot around the same
memory; ``site_memory_file`` keeps it across restarts (read at start, written at start and after every goal, the
goal in progress at shutdown too; a failed write is logged once and retried after the next goal); each change of
the site's verdict is one log line.
"""
from __future__ import annotations

from pathlib import Path

from l2b_nav.ros.params import ParameterError


class SiteKeeper:
    """The site's memory of one policy node; ``log`` has ``info`` and ``error`` (the node's logger)."""

    def __init__(self, path: str, log, num_threads: int | None = None):
        self.path = path  # site_memory_file ('' = this process only)
        self.log = log
        self.num_threads = num_threads
        self.site = None  # learn.site.SiteMemory, opened with the first robot
        self.verdict = None  # the verdict last logged
        self._saved = None  # the goal count last written (None: not yet)
        self._save_error = None  # the last failed write's message, logged once

    def robot(self, robust, what: str = ""):
        """The site's robot around ``robust`` (a loaded planner); ``what`` names the model for an error."""
        from l2b_nav.learn.handover import TRUSTING_MODEL, model_file
        from l2b_nav.learn.planner import load_planner
        from l2b_nav.learn.site import site_handover

        if not (robust.env_cfg.beep and robust.response_tracking):
            raise ParameterError(f"parameter site_memory=True is invalid with {what or 'this model'}: it needs an "
                                 "L2B-SARL model with response tracking (e.g. the bundled policy:=l2b_sarl); set "
                                 "site_memory:=false")
        trusting = load_planner(None, None, model_file(TRUSTING_MODEL), num_threads=self.num_threads)
        if self.site is None:
            self.site = self.open()
        return site_handover(robust, trusting, self.site)

    def open(self):
        """The site's memory: read from the file when it exists, else new (and the file written now, so that a path
        that cannot be written fails at start, not after the first goal)."""
        from l2b_nav.learn.site import SiteMemory

        path = self.path
        if path and Path(path).exists():
            try:
                site = SiteMemory.load(path)
            except ValueError as exc:
                raise ParameterError(f"parameter site_memory_file={path!r} is invalid: {exc}") from None
            self.log.info(f"site memory read from {path}: {site.episodes} goals, {site.observed} observed pedestrians")
            self._saved = site.episodes
            return site
        site = SiteMemory()
        if path:
            try:
                site.save(path)
            except OSError as exc:
                raise ParameterError(f"parameter site_memory_file={path!r} is invalid: it cannot be written "
                                     f"({exc.strerror or exc}); name a file in a writable folder, or '' to keep "
                                     "the site's memory in this process only") from None
            self._saved = site.episodes
        return site

    def save(self) -> None:
        """Write the file when the site remembered a goal since the last write; a failed write is logged once and
        the memory kept (the next goal tries again)."""
        site = self.site
        if site is None or not self.path or site.episodes == self._saved:
            return
        try:
            site.save(self.path)
        except OSError as exc:
            message = (f"site memory not written to {self.path} ({exc.strerror or exc}); kept in memory, retried "
                       "next goal")
            if message != self._save_error:
                self.log.error(message)
            self._save_error = message
            return
        self._saved, self._save_error = site.episodes, None

    def goal_done(self) -> None:
        """After the robot's reset (a new goal): the finished goal is in the memory; write it, log a new verdict."""
        if self.site is None:
            return
        self.save()
        verdict = self.site.verdict()
        if verdict != self.verdict:
            self.verdict = verdict
            lo, hi = self.site.bounds()
            s = self.site
            self.log.info(f"site: {verdict} ({s.responsive} of {s.observed} observed pedestrians responsive, 95 % "
                          f"interval [{lo:.3f}, {hi:.3f}], trust {s.trust:g}, {s.episodes} goals)")

    def close(self, robot) -> None:
        """At shutdown: the goal in progress joins the file too (a robot shut down after its last goal)."""
        if self.site is not None and self.path and robot is not None:
            robot.reset()
            self.save()

    def describe(self) -> str:
        """The start-up log's ``site_memory:`` part."""
        from l2b_nav.learn.handover import TRUSTING_MODEL
        from l2b_nav.learn.site import SITE_TRUST, SITE_WINDOW

        trust, window = (self.site.trust, self.site.window) if self.site is not None else (SITE_TRUST, SITE_WINDOW)
        return (f"site_memory: trusting_model={TRUSTING_MODEL} trust={trust:g} window={window} "
                f"site_memory_file={self.path or '(none)'}")
