"""The freezing-robot guard and the goal tie-break (learn.progress), and their use in Planner.decide."""
import numpy as np
import pytest

from l2b_nav.eval.runner import run_case
from l2b_nav.learn.planner import load_planner
from l2b_nav.learn.progress import FREE_RADIUS, ProgressGuard, check_tiebreak, check_window, free, goal_tiebreak


def robot_at(x, y, goal=(0.0, 4.0)):
    return np.array([x, y, 0.0, 0.0, 0.3, goal[0], goal[1], 1.0, 0.0, 1.0])


def test_engages_without_progress_and_releases_after_it():
    g = ProgressGuard(window=2.0, progress=0.5, release=1.0)
    for k in range(8):  # 1.75 s at 8 m: too early to judge
        g.observe(0.25 * k, 8.0)
    assert not g.engaged
    g.observe(2.0, 7.7)  # 0.3 m in 2 s
    assert g.engaged
    g.observe(2.25, 7.0)  # 0.7 m closer than where it engaged: not yet released
    assert g.engaged
    g.observe(2.5, 6.6)
    assert not g.engaged
    g.observe(2.75, 6.35)  # 2 s ago it was 8 m away: progress enough
    assert not g.engaged


def test_progress_keeps_it_off_and_a_new_episode_clears_it():
    g = ProgressGuard(window=2.0)
    for k in range(20):
        g.observe(0.25 * k, 8.0 - 0.25 * k)  # 1 m/s towards the goal
    assert not g.engaged
    for k in range(9):
        g.observe(5.0 + 0.25 * k, 3.0)
    assert g.engaged
    g.observe(0.0, 8.0)  # time went back: another episode
    assert not g.engaged and len(g._history) == 1


@pytest.mark.parametrize("rate, window", [(4, 20.0), (20, 4.0), (30, 2.5)])
def test_engages_at_any_observation_rate(rate, window):
    """The history spans the window in time, whatever the rate (a detector at 20-30 Hz, a 20 s window)."""
    g = ProgressGuard(window=window)
    k = 0
    while k / rate < window - 0.2:
        g.observe(k / rate, 8.0)
        k += 1
    assert not g.engaged
    while k / rate < window + 0.2:
        g.observe(k / rate, 8.0)
        k += 1
    assert g.engaged
    assert len(g._history) <= rate * window + 2  # bounded by the window, not by the episode


def test_window_zero_is_off():
    g = ProgressGuard(window=0.0)
    for k in range(40):
        g.observe(0.25 * k, 8.0)
    assert not g.engaged and g._history == []  # off: it keeps nothing


@pytest.mark.parametrize("bad", [-1.0, 61.0, float("nan"), "2", True])
def test_bad_windows_are_rejected(bad):
    with pytest.raises(ValueError, match="stall_window=.* is invalid"):
        check_window(bad)


def engaged_guard():
    g = ProgressGuard(window=1.0)
    for k in range(6):
        g.observe(0.25 * k, 8.0)
    assert g.engaged
    return g


def test_allows_only_safe_progress_in_a_quiet_scene():
    g = engaged_guard()
    robot = robot_at(0.0, -4.0)
    humans = np.array([[0.0, -3.0, 0.01, 0.0, 0.3]])  # someone stands 1 m ahead, on the way to the goal
    nxt = np.tile(robot, (3, 1))
    nxt[:, 0:2] = [[0.0, -3.75], [0.25, -4.0], [-0.18, -3.82]]  # north (collides), east, north-west
    collides = np.array([True, False, False])
    assert g.allowed(robot, humans, nxt, collides).tolist() == [False, False, True]
    assert g.allowed(robot, humans, nxt, np.ones(3, bool)) is None  # nothing safe: the planner keeps its choice



def test_an_arrival_that_collides_is_not_allowed():
    """The world scores a collision before an arrival, so a step onto the goal through someone is a collision: the
    planner passes the predictor's own collision flags (Lookahead.collided), not 'terminal and not arrived'."""
    from l2b_nav.learn.predictor import predict

    p = load_planner("l2b_sarl", 0.2)
    robot = robot_at(0.0, 3.8)[None]  # 0.2 m from the goal (0, 4): every step north arrives
    humans = np.array([[[0.0, 4.1, 0.0, 0.0, 0.3]]])  # someone stands on the goal
    look = predict(p.env_cfg, p.actions, robot, humans, np.ones((1, 1), bool), np.array([5.0]))
    north = int(np.flatnonzero((p.actions[:, 0] == 0) & (p.actions[:, 1] > 0) & (p.actions[:, 2] < 0.5))[0])
    assert look.terminal[0, north] and look.collided[0, north]
    g = engaged_guard()
    allowed = g.allowed(robot[0], humans[0], look.robot[0], look.collided[0])
    assert allowed is None or not allowed[north]


def test_never_acts_among_moving_pedestrians():
    g = engaged_guard()
    robot = robot_at(0.0, -4.0)
    walking = np.array([[1.5, -4.0, -1.0, 0.0, 0.3]])  # 1.5 m away, walking at 1 m/s
    far = np.array([[5.0, -4.0, -1.0, 0.0, 0.3]])  # walking, but beyond the quiet radius
    nxt = np.tile(robot, (1, 1))
    nxt[0, 1] = -3.75
    assert g.allowed(robot, walking, nxt, np.zeros(1, bool)) is None
    assert g.allowed(robot, far, nxt, np.zeros(1, bool)).tolist() == [True]


def test_guard_changes_nothing_until_it_engages():
    """Step by step, a guarded planner decides as the plain one until its guard engages (then the plain one's
    state is no longer the same)."""
    plain = load_planner("l2b_sarl", 0.2, stall_window=0.0, goal_tiebreak=0.0)
    guarded = load_planner("l2b_sarl", 0.2, stall_window=2.0, goal_tiebreak=0.0)
    cfg = plain.env_cfg.replace(num_humans=10)
    from l2b_nav.sim.scenario import case_rng, circle_crossing
    from l2b_nav.sim.world import World

    world = World(cfg, circle_crossing(cfg, case_rng("test", 1)))
    plain.reset()
    guarded.reset()
    steps = 0
    while not world.done and not guarded._guard.engaged:
        r, h = world.robot_state(), world.human_states()
        a, b = plain.decide(r, h, world.time), guarded.decide(r, h, world.time)
        if guarded._guard.engaged:
            break
        assert (a.action, a.beep) == (b.action, b.beep)
        world.step(a.vx, a.vy, a.beep)
        steps += 1
    assert steps >= 8


def test_a_decision_that_observes_nothing_leaves_the_guard_as_it_was():
    """decide(observe=False, record=False), the policy node's prewarm, changes no guard state."""
    p = load_planner("l2b_sarl", 0.2, stall_window=1.0)
    p.reset()
    robot, humans = robot_at(0.0, -4.0), np.array([[3.0, 0.0, 0.0, 0.0, 0.3]])
    for k in range(3):
        p.decide(robot, humans, 0.25 * k)
    before = (list(p._guard._history), p._guard._engaged_at)
    for k in range(10):
        p.decide(robot, humans, 1.0 + 0.25 * k, observe=False, record=False)
    assert (list(p._guard._history), p._guard._engaged_at) == before
    for k in range(3):  # observed, it engages: 1 s at the same distance
        p.decide(robot, humans, 0.75 + 0.25 * k)
    assert p._guard.engaged
    p.reset()
    assert not p._guard.engaged and p._guard._history == []


def test_stall_window_setting():
    p = load_planner("l2b_sarl", 0.2)
    assert p.stall_window == 2.0  # load_planner's default: the policy node's
    p.stall_window = 3.0
    assert p.stall_window == 3.0
    with pytest.raises(ValueError, match="stall_window=-1.0 is invalid"):
        p.stall_window = -1.0
    assert p.stall_window == 3.0
    with pytest.raises(ValueError, match="stall_window=99 is invalid"):
        load_planner("l2b_sarl", 0.2, stall_window=99)


# -- the goal tie-break ---------------------------------------------------------------------------------------------

def test_goal_tiebreak_takes_the_nearest_to_the_goal_within_the_margin():
    scores = np.array([0.50, 0.495, 0.48, 0.499])
    # predicted robot states: x, y at 0, 1 and the goal (0, 4) at 5, 6; distances to the goal 3.0, 2.5, 1.0, 2.5
    nxt = np.array([robot_at(0.0, y) for y in (1.0, 1.5, 3.0, 1.5)])
    every = np.arange(4)
    assert goal_tiebreak(every, scores, nxt, 0.0) == 0  # margin 0: the greedy choice
    assert goal_tiebreak(every, scores, nxt, 0.01) == 3  # 1 and 3 equally near: the higher score
    assert goal_tiebreak(every, scores, nxt, 0.05) == 2
    assert goal_tiebreak(np.array([0, 1]), scores, nxt, 0.05) == 1  # only among the candidates


def test_free_space_is_about_centres_within_the_radius():
    robot = robot_at(0.0, 0.0)
    assert free(robot, np.zeros((0, 5)))
    assert free(robot, np.array([[FREE_RADIUS + 0.01, 0.0, 0.0, 0.0, 0.3]]))
    assert not free(robot, np.array([[0.0, FREE_RADIUS - 0.01, 1.0, 0.0, 0.3]]))


def test_goal_tiebreak_heads_at_the_goal_in_an_empty_scene_and_leaves_crowded_ones_alone():
    plain = load_planner("l2b_sarl", 0.2, stall_window=0.0, goal_tiebreak=0.0)
    tie = load_planner("l2b_sarl", 0.2, stall_window=0.0, goal_tiebreak=1.0)
    robot, nobody = robot_at(0.0, -4.0, goal=(3.0, 4.0)), np.zeros((0, 5))
    dt = plain.env_cfg.time_step
    d_next = [np.hypot(3.0 - vx * dt, 4.0 - (-4.0 + vy * dt)) for vx, vy, _ in plain.actions]
    d = tie.decide(robot, nobody, 0.0)  # every action ties at margin 1: the step that ends nearest the goal
    assert d_next[d.action] == pytest.approx(min(d_next))
    near = np.array([[0.8, -3.0, -0.5, 0.2, 0.3], [-1.0, -2.5, 0.3, -0.4, 0.3]])  # within 2 m: greedy as plain
    for t in (0.0, 0.25, 0.5):
        a, b = plain.decide(robot, near, t), tie.decide(robot, near, t)
        assert (a.action, a.beep) == (b.action, b.beep)


def test_goal_tiebreak_trades_nothing_for_a_faster_arrival_on_a_quiet_case():
    """Test case 0 at N = 5 (the tie-break measured on validation, docs/results.md §W): the same outcome, and
    not slower."""
    plain = load_planner("l2b_sarl", 0.2, stall_window=2.0, goal_tiebreak=0.0)
    cfg = plain.env_cfg.replace(num_humans=5)
    a = run_case(plain, cfg, 0).metrics
    b = run_case(load_planner("l2b_sarl", 0.2, stall_window=2.0, goal_tiebreak=0.01), cfg, 0).metrics
    assert a.outcome == b.outcome == "success"
    assert b.time <= a.time and b.path_length <= a.path_length + 1e-9


def test_goal_tiebreak_setting():
    p = load_planner("l2b_sarl", 0.2)
    assert p.goal_tiebreak == 0.01  # load_planner's default: the policy node's
    p.goal_tiebreak = 0.01
    assert p.goal_tiebreak == 0.01
    for bad in (1.5, -0.1, float("nan"), True):
        with pytest.raises(ValueError, match="goal_tiebreak=.* is invalid"):
            p.goal_tiebreak = bad
    assert p.goal_tiebreak == 0.01 and check_tiebreak(0) == 0.0
    with pytest.raises(ValueError, match="goal_tiebreak=2 is invalid"):
        load_planner("l2b_sarl", 0.2, goal_tiebreak=2)
