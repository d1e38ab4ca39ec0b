"""l2b_nav.ros.site_keeper: the policy node's site_memory wiring, without ROS."""
from __future__ import annotations

import json

import pytest

from l2b_nav.learn.handover import Handover
from l2b_nav.learn.planner import load_planner
from l2b_nav.learn.site import SITE_TRUST, SITE_WINDOW
from l2b_nav.ros.params import ParameterError
from l2b_nav.ros.site_keeper import SiteKeeper


class Log:
    def __init__(self):
        self.lines = []

    def info(self, line):
        self.lines.append(("info", line))

    def error(self, line):
        self.lines.append(("error", line))


def test_robot_is_the_site_handover_with_fixed_settings_and_one_memory_across_models():
    log = Log()
    keeper = SiteKeeper("", log, num_threads=1)
    h = keeper.robot(load_planner("l2b_sarl", 0.2, num_threads=1))
    assert isinstance(h, Handover) and h.answers == 2
    assert (h.site.trust, h.site.window) == (SITE_TRUST, SITE_WINDOW) and h.site is keeper.site
    assert h.meta["handover_to"]["beta"] == 0.2 and h.trusting is not h.robust
    again = keeper.robot(load_planner("l2b_sarl", 0.4, num_threads=1))  # a model switch: the same memory
    assert again.site is h.site and again.robust.meta["beta"] == 0.4
    assert keeper.describe() == ("site_memory: trusting_model=l2b_sarl_beta0.2_paperworld.pt trust=0.95 "
                                 "window=250 site_memory_file=(none)")


def test_robot_needs_l2b_sarl_with_response_tracking():
    with pytest.raises(ParameterError, match="site_memory=True is invalid with policy='sarl'") as e:
        SiteKeeper("", Log()).robot(load_planner("sarl", 0.2, num_threads=1), "policy='sarl'")
    assert "\n" not in str(e.value) and "site_memory:=false" in str(e.value)


def test_verdict_logged_on_change_and_the_file_written_after_each_goal(tmp_path):
    path = tmp_path / "site.json"
    log = Log()
    keeper = SiteKeeper(str(path), log)
    site = keeper.open()
    keeper.site = site
    assert json.loads(path.read_text())["episodes"] == 0  # written at start: an unwritable path fails there
    keeper.goal_done()
    assert log.lines[-1][1].startswith("site: unknown (0 of 0 observed pedestrians responsive")
    keeper.goal_done()
    assert len(log.lines) == 1  # no change: no line
    site.remember([1.0] * 100)
    keeper.goal_done()
    assert log.lines[-1][1].startswith("site: trusted (100 of 100 observed pedestrians responsive, 95 % interval")
    assert json.loads(path.read_text())["observed"] == 100


def test_a_failed_write_is_logged_once_and_retried(tmp_path):
    path = tmp_path / "site.json"
    log = Log()
    keeper = SiteKeeper(str(path), log)
    keeper.site = keeper.open()
    save = keeper.site.save

    def full_disk(_path):
        raise OSError(28, "No space left on device")

    keeper.site.save = full_disk
    for _ in range(2):
        keeper.site.remember([1.0] * 5)
        keeper.save()
    errors = [line for kind, line in log.lines if kind == "error"]
    assert len(errors) == 1 and "No space left on device" in errors[0] and "retried next goal" in errors[0]
    keeper.site.save = save
    keeper.save()
    assert json.loads(path.read_text())["observed"] == 10


def test_file_read_at_start_corrupt_or_unwritable_refused(tmp_path):
    path = tmp_path / "site.json"
    first = SiteKeeper(str(path), Log())
    first.site = first.open()
    first.site.remember([1.0] * 3)
    first.save()
    log = Log()
    site = SiteKeeper(str(path), log).open()
    assert site.observed == 3 and log.lines == [("info", f"site memory read from {path}: 1 goals, 3 observed "
                                                         "pedestrians")]
    path.write_text('{"format": "l2b_nav.site_memory/1", "verdicts": "1x"}')
    with pytest.raises(ParameterError) as e:
        SiteKeeper(str(path), Log()).open()
    assert f"site_memory_file={str(path)!r} is invalid" in str(e.value) and "delete it" in str(e.value)
    with pytest.raises(ParameterError, match="cannot be written"):
        SiteKeeper(str(tmp_path / "no_such_folder" / "s.json"), Log()).open()
    assert SiteKeeper("", Log()).open().episodes == 0  # no file: this process only


def test_close_saves_the_goal_in_progress(tmp_path):
    path = tmp_path / "site.json"
    keeper = SiteKeeper(str(path), Log())
    keeper.site = keeper.open()

    class Robot:  # the handover's reset moves the goal's pedestrians into the memory
        def reset(self):
            keeper.site.remember([0.0, 1.0])

    keeper.close(Robot())
    assert json.loads(path.read_text())["observed"] == 2
    SiteKeeper("", Log()).close(Robot())  # no file, no site: nothing to do
