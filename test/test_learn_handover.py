"""learn.handover: the robust planner judges the crowd by its responses to beeps, hands over to a trusting
planner only on evidence, hands back on the first ignored beep."""

import numpy as np
import pytest

from l2b_nav.learn.handover import REFUTE, Handover
from l2b_nav.learn.planner import Planner, load_planner
from l2b_nav.sim.config import EnvConfig
from l2b_nav.sim.scenario import case_rng, circle_crossing
from l2b_nav.sim.world import World


def _world(n: int, case: int, **env) -> World:
    cfg = EnvConfig(num_humans=n).replace(**env)
    return World(cfg, circle_crossing(cfg, case_rng("val", case)))


def run_states(robot: Handover, world: World) -> list[str]:
    """One episode from ``robot.reset()``: the robot's state at each decision."""
    robot.reset()
    states = []
    while not world.done:
        d = robot.decide(world.robot_state(), world.human_states(), world.time)
        states.append(robot.state)
        world.step(d.vx, d.vy, d.beep)
    return states


def _untrained(tracking: bool = True) -> Planner:
    planner = Planner.untrained("l2b_sarl", seed=3)
    planner.response_tracking = tracking
    return planner


def test_a_crowd_that_obeys_is_handed_over_on_enough_answers_and_one_that_ignores_never():
    robust = load_planner("l2b_sarl", 0.2, stall_window=2.0, goal_tiebreak=0.01)
    handover = Handover(robust, _untrained(False), answers=2)
    over = 0
    for case in range(8):
        states = run_states(handover, _world(15, case))
        if "trusting" in states:
            over += 1
            seen = handover.responses()
            assert len(seen) >= 2 and handover.handed_over > 0.0
    assert over >= 3, over  # a crowd that obeys every beep is recognised in most N = 15 cases
    for case in range(8):  # nobody reacts: every beep is answered by nothing, never a handover
        states = run_states(handover, _world(15, case, compliance=0.0))
        assert "trusting" not in states
        assert states[-1] == "judging" or min(handover.responses()) < REFUTE
    with pytest.raises(ValueError, match="trusting planner"):
        Handover(robust, None)
    with pytest.raises(ValueError, match="answers=0 is invalid"):
        Handover(robust, _untrained(False), answers=0)


def test_the_first_ignored_beep_hands_back_for_good():
    robust = load_planner("l2b_sarl", 0.2, stall_window=2.0, goal_tiebreak=0.01)
    handover = Handover(robust, _untrained(False), answers=1)
    states = run_states(handover, _world(15, 0, compliance=0.0))
    assert "trusting" not in states and states[-1] == "robust" and handover.handed_back is not None
    assert states.index("robust") == len(states) - states[::-1].index("judging")  # never judging again


def test_a_beep_scores_whom_it_reaches_with_a_measurable_push():
    """``ResponseTracker.scored``: the pedestrians the next observation scores (what ``record`` queues and what a
    probe asks for): reached by the beep, with a predicted push of at least MIN_PUSH. In steer a pedestrian
    already walking away at escape_speed cannot be pushed any further, so it tells nothing."""
    from l2b_nav.learn.response import ResponseTracker

    tracker = ResponseTracker(EnvConfig().replace(reaction="steer"))
    robot = np.array([0.0, 0.0, 0.0, 1.0, 0.3, 0.0, 4.0, 1.0, 0.0, 0.0])
    humans = np.array([[0.0, 0.8, 0.0, 0.0, 0.3],  # ahead, standing: pushed away
                       [0.0, 0.8, 0.0, 1.5, 0.3],  # ahead, already walking away at escape_speed
                       [0.0, -0.8, 0.0, 0.0, 0.3],  # behind: not reached by a front beep
                       [3.0, 0.0, 0.0, 0.0, 0.3]])  # out of range
    assert [i for i, *_ in tracker.scored(robot, humans, np.arange(4), 0.0, 1.0)] == [0]
    evac = ResponseTracker(EnvConfig())  # evac adds the whole escape: both ahead are scored
    assert [i for i, *_ in evac.scored(robot, humans, np.arange(4), 0.0, 1.0)] == [0, 1]
    tracker.record(robot, humans, np.arange(4) + 10, 0.0, 1.0, beep=True)
    assert [p[0] for p in tracker._pending] == [10]
    tracker.record(robot, humans, np.arange(4) + 10, 0.0, 1.0, beep=False)  # no beep: nothing more to score
    assert len(tracker._pending) == 1


def test_a_trusting_planner_decides_after_the_handover_with_the_shared_evidence():
    robust = load_planner("l2b_sarl", 0.2, stall_window=2.0, goal_tiebreak=0.01)
    trusting = _untrained(False)
    handover = Handover(robust, trusting, answers=1)
    assert trusting.response_tracking and trusting.tracker is robust.tracker  # with the shared tracker
    assert trusting.guard is robust.guard
    for case in range(8):  # the first case whose crowd is seen to obey
        world = _world(15, case)
        handover.reset()
        while not world.done and handover.state == "judging":
            d = handover.decide(world.robot_state(), world.human_states(), world.time)
            world.step(d.vx, d.vy, d.beep)
        if handover.state == "trusting":
            break
    assert handover.state == "trusting"
    robot, humans = world.robot_state(), world.human_states()
    d = handover.decide(robot, humans, world.time)
    assert d.action == trusting.decide(robot, humans, world.time, observe=False, record=False).action


def test_run_cases_keeps_what_a_decision_maker_adds_to_each_episode():
    from l2b_nav.eval.runner import run_cases

    eps = run_cases(_counting, (), [5], [0, 1, 2], "val", workers=1)[5]
    assert [e["case"] for e in eps] == [0, 1, 2] and [e["episode"] for e in eps] == [1, 2, 3]
    assert all(e["outcome"] in ("success", "collision", "timeout") for e in eps)


class _Counting:
    """Decides like the bundled model and numbers its episodes (``episode_extra``)."""

    def __init__(self):
        self.planner, self.episodes = load_planner("l2b_sarl", 0.2), 0
        self.env_cfg = self.planner.env_cfg

    def reset(self):
        self.planner.reset()
        self.episodes += 1

    def decide(self, robot, humans, t):
        return self.planner.decide(robot, humans, t)

    def episode_extra(self):
        return {"episode": self.episodes}


def _counting():
    return _Counting()


