"""Differential-drive (unicycle) kinematics, its action set, the lookahead's agreement with the world, profiles."""
from __future__ import annotations

import math

import numpy as np
import pytest

from l2b_nav.learn import profile
from l2b_nav.learn.planner import Decision, Planner, bundled_model_path
from l2b_nav.learn.predictor import predict
from l2b_nav.learn.tracker import track
from l2b_nav.sim.actions import action_table, num_actions
from l2b_nav.sim.config import EnvConfig
from l2b_nav.sim.kinematics import arc
from l2b_nav.sim.scenario import case_rng, circle_crossing
from l2b_nav.sim.world import World

UNI = EnvConfig(kinematics="unicycle", num_humans=5)


def test_arc_is_exact_circle_and_straight_line():
    # a quarter circle of radius 1 from the origin heading +x, turning left: ends at (1, 1) heading +y
    x, y, th = arc(0.0, 0.0, 0.0, math.pi / 2, math.pi / 2, 1.0)
    assert (x, y, th) == pytest.approx((1.0, 1.0, math.pi / 2), abs=1e-12)
    x, y, th = arc(1.0, 2.0, math.pi / 4, 2.0, 0.0, 0.5)  # straight
    assert (x, y, th) == pytest.approx((1.0 + math.sqrt(0.5), 2.0 + math.sqrt(0.5), math.pi / 4), abs=1e-12)
    # every point of an arc lies on its circle: centre (0, 1/omega) for a start at the origin heading +x
    for w in (0.3, -1.7, 2.0):
        x, y, _ = arc(0.0, 0.0, 0.0, 1.0, w, 0.25)
        assert math.hypot(x, y - 1.0 / w) == pytest.approx(abs(1.0 / w), abs=1e-12)


def test_unicycle_starts_facing_goal_and_heading_is_in_the_state():
    w = World(UNI, circle_crossing(UNI, case_rng("test", 3)))
    g = w.robot_goal - w.robot_pos
    assert w.robot_state()[8] == pytest.approx(math.atan2(g[1], g[0]))
    w.step(0.5, 1.0, False)
    assert w.robot_state()[8] == pytest.approx(math.atan2(g[1], g[0]) + 0.25)
    vx, vy, th = w.robot_state()[2], w.robot_state()[3], w.robot_state()[8]
    assert (vx, vy) == pytest.approx((0.5 * math.cos(th), 0.5 * math.sin(th)))  # odometry's velocity
    holo = World(EnvConfig(), circle_crossing(EnvConfig(), case_rng("test", 3)))
    assert holo.robot_state()[8] == 0.0


def test_unicycle_limits_clip_speed_turn_rate_and_their_changes():
    cfg = UNI.replace(accel_max=2.0, angular_accel_max=4.0, num_humans=0)
    w = World(cfg, circle_crossing(cfg, case_rng("test", 0)))
    (v, om), _, _ = w.motion(5.0, 9.0)
    assert (v, om) == pytest.approx((0.5, 1.0))  # dv <= 2 * 0.25, domega <= 4 * 0.25
    w.step(5.0, 9.0, False)
    w.step(5.0, 9.0, False)
    assert (w.robot_speed, w.robot_omega) == pytest.approx((1.0, 2.0))  # v_pref, omega_max
    (v, om), _, _ = w.motion(-1.0, -9.0)
    assert (v, om) == pytest.approx((0.5, 1.0))  # no reverse: v >= 0; and the changes stay limited
    free = World(UNI.replace(num_humans=0), circle_crossing(UNI.replace(num_humans=0), case_rng("test", 0)))
    assert free.motion(-1.0, -9.0)[0] == (0.0, -2.0)


def test_holonomic_accel_limit_and_default_unlimited():
    cfg = EnvConfig(num_humans=0, accel_max=2.0)
    w = World(cfg, circle_crossing(cfg, case_rng("test", 0)))
    (vx, vy), _, _ = w.motion(0.0, 1.0)
    assert (vx, vy) == pytest.approx((0.0, 0.5))
    plain = World(EnvConfig(num_humans=0), circle_crossing(EnvConfig(num_humans=0), case_rng("test", 0)))
    assert plain.motion(0.0, 1.0)[0] == (0.0, 1.0)


@pytest.mark.parametrize("changes, match", [
    ({"kinematics": "tank"}, r"kinematics='tank' is invalid: expected one of \['holonomic', 'unicycle'\]"),
    ({"accel_max": -1.0}, r"accel_max=-1.0 is invalid"),
    ({"angular_accel_max": -0.5}, r"angular_accel_max=-0.5 is invalid"),
    ({"omega_max": 0.0}, r"omega_max=0.0 is invalid"),
])
def test_bad_kinematics_are_one_clear_line(changes, match):
    with pytest.raises(ValueError, match=match) as err:
        EnvConfig(**changes)
    assert "\n" not in str(err.value)


def test_unicycle_action_indices():
    t = action_table(True, 1.0, "unicycle", 2.0)
    assert t.shape == (25, 3) and num_actions(True, "unicycle") == 25 and num_actions(False, "unicycle") == 13
    assert tuple(t[0]) == (0.5, -2.0, 0.0) and tuple(t[2]) == (0.5, 0.0, 0.0) and tuple(t[7]) == (1.0, 0.0, 0.0)
    assert tuple(t[10]) == (0.0, -2.0, 0.0) and tuple(t[11]) == (0.0, 2.0, 0.0)
    assert (t[12:24, :2] == t[:12, :2]).all() and (t[12:24, 2] == 1.0).all() and (t[:12, 2] == 0.0).all()
    assert tuple(t[24]) == (0.0, 0.0, 0.0)
    s = action_table(False, 0.5, "unicycle", 1.0)
    assert s.shape == (13, 3) and tuple(s[9]) == (0.5, 1.0, 0.0) and tuple(s[12]) == (0.0, 0.0, 0.0)


@pytest.mark.parametrize("limits", [{}, {"accel_max": 2.0, "angular_accel_max": 4.0}])
def test_lookahead_predicts_the_worlds_robot_after_every_action(limits):
    """predict's next robot state (position, heading, velocity) and the executed command are the world's, for
    every action of the 25-set, from a moving and turning robot."""
    cfg = UNI.replace(**limits)
    w = World(cfg, circle_crossing(cfg, case_rng("test", 7)))
    w.step(1.0, 1.0, False)
    w.step(1.0, 2.0, False)
    actions = action_table(True, cfg.v_pref, "unicycle", cfg.omega_max)
    robot = w.robot_state()[None]
    humans = w.human_states()[None]
    look = predict(cfg, actions, robot, humans, np.ones((1, 5), bool), np.array([w.time]),
                   omega=np.array([w.robot_omega]))
    for k, (u0, u1, beep) in enumerate(actions):
        twin = w.clone()
        (c0, c1), vel, _ = twin.motion(u0, u1)
        twin.step(u0, u1, bool(beep))
        state = twin.robot_state()
        np.testing.assert_allclose(look.robot[0, k, [0, 1, 8]], state[[0, 1, 8]], atol=1e-12)
        np.testing.assert_allclose(look.robot[0, k, 2:4], state[2:4], atol=1e-12)
        np.testing.assert_allclose(look.command[0, k], (c0, c1), atol=1e-12)
        np.testing.assert_allclose(look.velocity[0, k], vel, atol=1e-12)


def test_unicycle_planner_decides_a_command_the_world_runs():
    planner = Planner.untrained("l2b_sarl", UNI)
    assert planner.heading_feature and len(planner.actions) == 25
    assert planner.file_signature()["feature_layout"].startswith("self:d_g,v_pref,radius,vx,vy,r_b,cos_heading")
    w = World(planner.env_cfg, circle_crossing(planner.env_cfg, case_rng("test", 1)))
    for _ in range(5):
        d = planner.decide(w.robot_state(), w.human_states(), w.time, omega=w.robot_omega)
        assert d.command("unicycle") == (d.v, d.omega) and d.v >= 0.0
        w.step(*d.command("unicycle"), d.beep)
    holo = Planner.untrained("l2b_sarl")
    d = holo.decide(World(EnvConfig()).robot_state(), np.zeros((0, 5)))
    assert d.omega == 0.0 and d.v == pytest.approx(math.hypot(d.vx, d.vy))
    assert Decision(0.6, 0.8, False, -1).v == pytest.approx(1.0)


def test_tracker_steers_at_the_command_and_scales_speed_by_the_heading_error():
    assert track(UNI, 1.0, 0.0, 0.0) == (1.0, 0.0)
    v, w = track(UNI, 0.0, 1.0, 0.0)  # 90 degrees off: turn at omega_max, no speed
    assert (v, w) == pytest.approx((0.0, 2.0), abs=1e-12)
    v, w = track(UNI, math.cos(0.1), math.sin(0.1), 0.0)  # small error: reached within the step
    assert (v, w) == pytest.approx((math.cos(0.1), 0.4))
    assert track(UNI, -1.0, 0.0, 0.0)[0] == 0.0  # behind: no reverse


def test_bundled_names():
    assert bundled_model_path("l2b_sarl", 0.2, "unicycle").name == "l2b_sarl_beta0.2_unicycle.pt"
    assert bundled_model_path("sarl", None, "unicycle").name == "sarl_unicycle.pt"
    assert bundled_model_path("l2b_sarl", 0.2).name == "l2b_sarl_beta0.2.pt"
    with pytest.raises(ValueError, match="kinematics='diff' is invalid"):
        bundled_model_path("sarl", None, "diff")


def test_profile_check():
    paper = {}  # no profile: the paper's robot only
    profile.check(paper, kinematics="holonomic", robot_radius=0.3, v_pref=1.0, accel_max=0.0)
    for kwargs, match in [({"kinematics": "unicycle"}, "kinematics='unicycle'"),
                          ({"robot_radius": 0.4}, "robot_radius=0.4 m"),
                          ({"v_pref": 0.5}, "v_pref=0.5 m/s"),
                          ({"accel_max": 1.0}, "accel_max=1, but .*without that limit"),
                          ({"accel_max": -1.0}, "accel_max=-1 is invalid")]:
        with pytest.raises(ValueError, match=match) as err:
            profile.check(paper, **kwargs)
        assert "\n" not in str(err.value)
    meta = {"profile": {**profile.profile_of(UNI.replace(accel_max=2.0)), "robot_radius": [0.2, 0.4]}}  # a range record
    profile.check(meta, kinematics="unicycle", robot_radius=0.25, v_pref=1.0, omega_max=2.5, accel_max=3.0)
    with pytest.raises(ValueError, match="omega_max=1 is below the 2"):
        profile.check(meta, kinematics="unicycle", omega_max=1.0)
    with pytest.raises(ValueError, match=r"robot_radius=0.5 m, but it was trained for \[0.2, 0.4\] m"):
        profile.check(meta, robot_radius=0.5)


def test_time_limit_scales_with_the_robots_speed():
    assert EnvConfig().t_lim == 25.0
    assert EnvConfig(v_pref=0.5).t_lim == 50.0
