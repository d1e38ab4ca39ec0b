"""learn.site: a robot remembers over its episodes whether the site's crowd obeys beeps, starts trusted episodes
with the trusting planner as trained, distrusted ones with the robust planner alone, and keeps learning."""
import pytest

from l2b_nav.learn.handover import REFUTE, Handover
from l2b_nav.learn.planner import MODELS_DIR, load_planner
from l2b_nav.learn.site import SITE_TRUST, SiteMemory, check_site, site_handover
from l2b_nav.sim.config import EnvConfig
from l2b_nav.sim.scenario import case_rng, circle_crossing
from l2b_nav.sim.world import World

from .test_learn_handover import run_states


def test_a_site_is_trusted_only_on_a_long_run_of_responsive_pedestrians():
    site = SiteMemory(trust=0.95, window=250)
    assert site.verdict() == "unknown" and site.bounds() == (0.0, 1.0)
    for _ in range(10):
        site.remember([1.0, 0.9, 0.6])  # 30 responsive: not yet enough for a lower bound of 0.95
    assert site.verdict() == "unknown" and site.observed == 30
    for _ in range(20):
        site.remember([1.0, 0.8, REFUTE])  # REFUTE itself counts as responsive
    assert site.verdict() == "trusted" and site.bounds()[0] >= 0.95 and site.episodes == 30
    site.remember([0.0] * 3)  # three who ignored beeps pull the lower bound under the trust
    assert site.verdict() == "unknown"
    frozen = SiteMemory(0.95, 250)
    frozen.frozen = True
    frozen.remember([0.0] * 50)
    assert frozen.observed == 0 and frozen.verdict() == "unknown"


def test_a_site_that_ignores_beeps_is_distrusted_and_the_window_forgets():
    site = SiteMemory(trust=0.95, window=20)
    site.remember([0.0, 0.2, 1.0])
    assert site.verdict() == "distrusted" and site.responsive == 1
    for _ in range(10):  # the site changed: the window keeps the newest 20, every one responsive
        site.remember([1.0, 1.0])
    assert site.observed == 20 and site.responsive == 20 and site.verdict() == "unknown"  # 20/20: lower 0.84


@pytest.mark.parametrize("trust, window", [(1.0, 250), (0.0, 250), ("high", 250), (0.9, 0), (0.9, 2.5)])
def test_bad_site_settings_give_one_line_errors(trust, window):
    with pytest.raises(ValueError) as e:
        check_site(trust, window)
    assert "\n" not in str(e.value) and ("site_trust" in str(e.value) or "site_window" in str(e.value))


def _robot(site: SiteMemory) -> Handover:
    robust = load_planner("l2b_sarl", 0.2, stall_window=2.0, goal_tiebreak=0.01)
    trusting = load_planner(None, None, MODELS_DIR / "l2b_sarl_beta0.2_paperworld.pt")
    return site_handover(robust, trusting, site)


def _episode(robot: Handover, case: int, **env) -> list[str]:
    cfg = EnvConfig(num_humans=10).replace(**env)
    return run_states(robot, World(cfg, circle_crossing(cfg, case_rng("val", case))))


def test_episodes_teach_the_site_and_its_verdict_starts_the_next_episode():
    site = SiteMemory(trust=0.6, window=250)  # a low trust: a few episodes are enough
    robot = _robot(site)
    assert robot.verdict == "unknown" and robot.state == "judging" and robot.trusting.response_tracking
    case = 0
    while site.verdict() == "unknown" and case < 20:
        _episode(robot, case)
        case += 1
    robot.reset()  # the last episode joins the memory
    assert site.verdict() == "trusted" and site.episodes == case and site.observed >= 5
    states = _episode(robot, 100)
    assert states[0] == "trusting" and robot.handed_over == 0.0 and robot.verdict == "trusted"
    assert not robot.trusting.response_tracking  # a trusted site: the trusting planner as it was trained
    refuted = SiteMemory(trust=0.6, window=250)
    refuted.remember([0.0, 0.0, 0.1])
    robot = _robot(refuted)
    assert robot.verdict == "distrusted"
    states = _episode(robot, 0, compliance=0.0)
    assert set(states) == {"robust"} and robot.handed_over is None and robot.handed_back is None


def test_a_trusted_site_still_hands_back_on_a_pedestrian_who_ignores_beeps():
    site = SiteMemory(trust=0.6, window=250)
    site.remember([1.0] * 30)
    robot = _robot(site)
    states = _episode(robot, 0, compliance=0.0)
    assert states[0] == "trusting" and states[-1] == "robust" and robot.handed_back is not None
    robot.reset()
    assert site.observed > 30 and site.responsive == 30  # what it saw this episode was remembered


def test_a_site_needs_a_trusting_planner():
    robust = load_planner("l2b_sarl", 0.2)
    with pytest.raises(ValueError, match="trusting planner"):
        site_handover(robust, None, SiteMemory())
    assert SITE_TRUST == SiteMemory().trust


def test_a_decision_that_neither_observes_nor_records_changes_nothing():
    """The policy node's prewarm (``decide(observe=False, record=False)``) leaves the robot's evidence as it was;
    ``record`` then reports the command actually sent."""
    import copy

    robot = _robot(SiteMemory(trust=0.6))
    cfg = EnvConfig(num_humans=10)
    world = World(cfg, circle_crossing(cfg, case_rng("val", 1)))
    robot.reset()
    while world.time < 3.5 and not world.done:
        d = robot.decide(world.robot_state(), world.human_states(), world.time)
        world.step(d.vx, d.vy, d.beep)
    before = copy.deepcopy((robot.tracker.__dict__, robot.guard.__dict__, robot.state))
    rs, hs = world.robot_state(), world.human_states()
    d = robot.decide(rs, hs, world.time, observe=False, record=False)
    assert copy.deepcopy((robot.tracker.__dict__, robot.guard.__dict__, robot.state)) == before
    pending = len(robot.tracker._pending)
    reached = robot.tracker.scored(rs, hs, list(range(10)), d.vx, d.vy)
    assert reached  # this scene has a pedestrian within the beep's reach
    robot.record(rs, hs, d.vx, d.vy, True)
    assert len(robot.tracker._pending) == pending + len(reached)


def test_a_saved_site_memory_reads_back_with_its_verdict_and_keeps_the_newest_of_a_smaller_window(tmp_path):
    site = SiteMemory(trust=0.95, window=250)
    for _ in range(75):
        site.remember([1.0, 0.9])
    site.remember([0.0])  # the newest: one who ignored beeps
    path = tmp_path / "site.json"
    site.save(path)
    back = SiteMemory.load(path, 0.95, 250)
    assert (back.observed, back.responsive, back.episodes, back.verdict()) == (151, 150, 76, site.verdict())
    assert back.verdict() == "trusted" and not list(tmp_path.glob(".*tmp"))  # no temporary file left behind
    small = SiteMemory.load(path, 0.95, 10)  # the newest ten: nine responsive, the last one not
    assert (small.observed, small.responsive) == (10, 9)


@pytest.mark.parametrize("text, why", [("{", "not JSON"), ('{"format": "other"}', "not a site memory"),
                                       ('{"format": "l2b_nav.site_memory/1", "verdicts": "10x", "episodes": 3}',
                                        "corrupt"),
                                       ('{"format": "l2b_nav.site_memory/1", "verdicts": "10", "episodes": -1}',
                                        "corrupt"), ("[1, 2]", "not a site memory")])
def test_a_corrupt_site_memory_file_gives_a_one_line_error_naming_it_and_the_fix(tmp_path, text, why):
    path = tmp_path / "site.json"
    path.write_text(text)
    with pytest.raises(ValueError) as e:
        SiteMemory.load(path)
    msg = str(e.value)
    assert "\n" not in msg and str(path) in msg and why in msg and "delete it" in msg
    with pytest.raises(ValueError, match="cannot be read"):
        SiteMemory.load(tmp_path / "missing.json")
