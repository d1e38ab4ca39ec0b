"""sense.sensor: what a limited people sensor gives the robot (range, field of view, occlusion, noise, misses)."""
import dataclasses
import math

import numpy as np
import pytest
import torch

from l2b_nav.eval.batched import run_batch
from l2b_nav.eval.cli import _load_trained
from l2b_nav.eval.runner import episode_env, run_case
from l2b_nav.ros.params import BUILTIN_POLICY_DEFAULTS
from l2b_nav.sense.sensor import Sensor, facing, visible
from l2b_nav.sense.tracking import FORGET_S, MARGIN_SIGMAS, MAX_SPEED, VelocityEstimator
from l2b_nav.sim.config import EnvConfig
from l2b_nav.sim.env import CrowdNavEnv
from l2b_nav.sim.scenario import Scenario, case_rng, circle_crossing
from l2b_nav.sim.world import World

R = np.full(8, 0.3)
ORIGIN = np.zeros(2)


def _robot(px=0.0, py=0.0, vx=0.0, vy=0.0, gx=0.0, gy=4.0, theta=0.0):
    return np.array([px, py, vx, vy, 0.3, gx, gy, 1.0, theta, 1.0])


# -- the ideal sensor is today's observation --------------------------------------------------------------
@pytest.mark.parametrize("changes", [{}, {"sensor_range": math.inf}, {"sensor_range": 0.0, "fov": 360}])
def test_ideal_sensor_observes_the_world_state_with_no_tracker(changes):
    cfg = EnvConfig(num_humans=10, **changes)
    assert cfg.ideal_sensor
    world = World(cfg, circle_crossing(cfg, case_rng("val", 3)))
    assert world.sensor is None
    for _ in range(5):
        humans, ids = world.observe()
        assert ids is None and np.array_equal(humans, world.human_states())
        world.step(0.0, 1.0, False)
    env = CrowdNavEnv(cfg)
    obs, _ = env.reset(options={"stream": "val", "case": 3})
    assert set(obs) == {"robot", "humans", "closest"}


@pytest.mark.parametrize("changes", [{"sensor_range": 4.0}, {"fov": 180.0}, {"occlusion": True},
                                     {"position_noise": 0.05}, {"miss_rate": 0.1}])
def test_any_sensing_key_puts_the_sensor_in_the_loop_and_keeps_the_layout(changes):
    ideal = EnvConfig(num_humans=15)
    cfg = ideal.replace(**changes)
    assert not cfg.ideal_sensor
    a, b = circle_crossing(ideal, case_rng("val", 7)), circle_crossing(cfg, case_rng("val", 7))
    assert np.array_equal(a.human_starts, b.human_starts) and np.array_equal(a.compliance_u, b.compliance_u)
    assert World(cfg, b).sensor is not None


# -- geometry ---------------------------------------------------------------------------------------------
def test_range_is_the_centre_distance():
    pos = np.array([[3.9, 0.0], [0.0, -4.0], [4.1, 0.0], [0.0, 10.0]])
    assert visible(ORIGIN, 0.0, pos, R[:4], 4.0, 360.0, False).tolist() == [True, True, False, False]
    assert visible(ORIGIN, 0.0, pos, R[:4], 0.0, 360.0, False).all()  # 0: unlimited
    assert visible(ORIGIN, 0.0, pos, R[:4], math.inf, 360.0, False).all()


def test_fov_is_centred_on_the_axis():
    pos = np.array([[2.0, 0.0], [0.0, 2.0], [0.0, -2.0], [-2.0, 0.0], [2.0, 1.9], [2.0, 2.1]])
    # a 90 degree cone around +x: (2, 0) and (2, 1.9) (43.5 deg), not (2, 2.1) (46.4 deg); around +y: (0, 2), (2, 2.1)
    assert visible(ORIGIN, math.pi / 2, pos, R[:6], 0.0, 90.0, False).tolist() == [0, 1, 0, 0, 0, 1]
    assert visible(ORIGIN, 0.0, pos, R[:6], 0.0, 90.0, False).tolist() == [1, 0, 0, 0, 1, 0]
    # 180 degrees: the half plane ahead, its edge included; the axis wraps around +-pi
    assert visible(ORIGIN, 0.0, pos, R[:6], 0.0, 180.0, False).tolist() == [1, 1, 1, 0, 1, 1]
    assert visible(ORIGIN, math.pi, pos, R[:6], 0.0, 90.0, False).tolist() == [0, 0, 0, 1, 0, 0]


def test_occlusion_hides_a_centre_bearing_behind_a_nearer_disc():
    # a disc of radius 0.3 at 1 m covers bearings within asin(0.3) = 17.46 deg
    def at(deg, d=3.0):
        return [d * math.cos(math.radians(deg)), d * math.sin(math.radians(deg))]

    for deg, hidden in ((0.0, True), (17.0, True), (-17.0, True), (18.0, False), (180.0, False)):
        pos = np.array([[1.0, 0.0], at(deg)])
        assert visible(ORIGIN, 0.0, pos, R[:2], 0.0, 360.0, True).tolist() == [True, not hidden], deg
        assert visible(ORIGIN, 0.0, pos, R[:2], 0.0, 360.0, False).all()
    # an occluder outside the field of view still hides; the nearer of two is never hidden by the farther
    assert visible(ORIGIN, 0.0, np.array([[1.0, 0.0], [3.0, 0.0]]), R[:2], 0.0, 360.0, True).tolist() == [1, 0]


def test_facing_of_each_robot():
    assert facing(_robot(vx=0.0, vy=0.0, gx=4.0, gy=0.0), unicycle=False) == 0.0  # at rest: towards the goal
    assert facing(_robot(vx=0.0, vy=0.0, gx=0.0, gy=4.0), unicycle=False) == pytest.approx(math.pi / 2)
    assert facing(_robot(vx=-1.0, vy=0.0), unicycle=False) == pytest.approx(math.pi)  # moving: its motion
    assert facing(_robot(vx=1.0, vy=0.0, theta=2.0), unicycle=True) == 2.0  # a unicycle: its heading


def test_a_holonomic_robot_at_rest_sees_towards_its_goal_in_the_world():
    scene = Scenario(np.array([0.0, -4.0]), np.array([0.0, 4.0]), np.array([[0.0, -2.0], [0.0, -6.0]]),
                     np.array([[0.0, -2.0], [0.0, -6.0]]), np.full(2, 0.3))
    world = World(EnvConfig(num_humans=2, fov=90.0), scene)
    humans, ids = world.observe()
    assert humans[:, :2].tolist() == [[0.0, -2.0]] and ids.tolist() == [0]


# -- streams, tracks, velocities ----------------------------------------------------------------------------
def _detections(cfg, case, steps=20):
    world = World(cfg, circle_crossing(cfg, case_rng("val", case)))
    out = []
    for _ in range(steps):
        out.append(world.sensor.detect(world.time, world.robot_state(), world.human_pos, world.human_radii))
        world.step(0.0, 0.0, False)
        if world.done:
            break
    return out


def test_noise_and_miss_streams_are_seeded_and_independent():
    noisy = EnvConfig(num_humans=10, position_noise=0.05)
    a, b = _detections(noisy, 4), _detections(noisy, 4)
    assert all(np.array_equal(x[1], y[1]) for x, y in zip(a, b))  # the same case: the same detections
    c = _detections(noisy, 5)
    assert not np.allclose(a[0][1] - circle_crossing(noisy, case_rng("val", 4)).human_starts,
                           c[0][1] - circle_crossing(noisy, case_rng("val", 5)).human_starts)  # another case's noise
    both = _detections(noisy.replace(miss_rate=0.3), 4)
    missed = total = 0
    assert len(a) == len(both) > 10
    for (ia, xa, _), (ib, xb, _) in zip(a, both):
        assert set(ib) <= set(ia)
        missed, total = missed + len(ia) - len(ib), total + len(ia)
        np.testing.assert_array_equal(xa[np.isin(ia, ib)], xb)  # the noise of who is seen does not change
    assert 0.15 * total < missed < 0.45 * total  # about 30 %


def test_a_track_keeps_its_id_and_is_coasted_within_the_forget_window():
    cfg = EnvConfig(num_humans=1, miss_rate=0.5)
    sensor = Sensor(cfg, None, 1)
    sensor._miss = _Scripted([0.9, 0.1, 0.1, 0.9] + [0.1] * 5 + [0.9, 0.9])  # seen, 2 missed, seen, 5 missed, seen
    ids, xs, t = [], [], 0.0
    for k in range(11):
        pos = np.array([[1.0 + 0.25 * k, 0.0]])  # walking at 1 m/s
        humans, i = sensor.observe(t, _robot(), pos, np.full(1, 0.3))
        ids.append((i.tolist(), humans[:, 2].round(9).tolist()))
        xs.append(humans[:, 0].round(9).tolist())
        t += 0.25
    assert ids[0] == ([0], [0.0])  # first sight: standing
    assert ids[1] == ([0], [0.0]) and xs[1] == [1.0]  # missed: the tracker coasts it where it was last seen
    assert ids[3] == ([0], [1.0])  # back after 0.75 s: the same track, velocity over the gap
    assert xs[4:8] == [[2.0], [2.25], [2.5], [2.75]]  # missed again: coasted at 1 m/s for up to FORGET_S
    assert ids[8] == ([], [])  # 1.25 s unseen: forgotten
    assert ids[9] == ([1], [0.0])  # after 1.5 s unseen (> FORGET_S): a new track
    assert ids[10] == ([1], [1.0])


class _Scripted:
    def __init__(self, values):
        self.values = list(values)

    def random(self, n):
        return np.array([self.values.pop(0) for _ in range(n)])


def test_tracker_defaults_are_the_policy_nodes():
    assert (MAX_SPEED, FORGET_S) == (BUILTIN_POLICY_DEFAULTS["max_human_speed"],
                                     BUILTIN_POLICY_DEFAULTS["observation_timeout"])


def test_exact_positions_give_the_world_velocities_after_first_sight():
    cfg = EnvConfig(num_humans=10, sensor_range=100.0)
    world = World(cfg, circle_crossing(cfg, case_rng("val", 2)))
    world.observe()
    for _ in range(6):
        world.step(0.0, 0.5, False)
        humans, ids = world.observe()
        np.testing.assert_allclose(humans, world.human_states()[ids], atol=1e-9)


def _walk_errors(sigma: float, tracker_sigma: float, seed: int = 0):
    """RMS errors (position, velocity) of a tracker told ``tracker_sigma`` on a pedestrian who walks at 1 m/s and
    turns halfway, detected every 0.25 s with noise ``sigma``, after a 2 s warm-up."""
    rng = np.random.default_rng(seed)
    est = VelocityEstimator(MAX_SPEED, FORGET_S, tracker_sigma)
    pos, vel, errs = np.zeros(2), np.array([1.0, 0.0]), []
    for k in range(80):
        if k == 40:
            vel = np.array([0.0, 1.0])
        pos = pos + 0.25 * vel
        xy, v, _ = est.update(0.25 * k, (pos + sigma * rng.standard_normal(2))[None], [7])
        if k >= 8:
            errs.append((np.hypot(*(xy[0] - pos)), np.hypot(*(v[0] - vel))))
    return np.sqrt(np.mean(np.square(errs), axis=0))


def test_the_filter_smooths_noisy_positions_and_velocities():
    raw_pos, raw_vel = _walk_errors(0.05, 0.0)  # finite differences: positions as detected
    pos, vel = _walk_errors(0.05, 0.05)
    assert 0.05 < raw_pos < 0.1 and raw_vel > 0.25  # sqrt(2) sigma and 2 sigma / dt
    assert pos < 0.95 * raw_pos and vel < 0.6 * raw_vel  # mostly the velocities: pedestrians turn


def test_exact_detections_are_tracked_as_detected_with_no_margin():
    est = VelocityEstimator(MAX_SPEED, FORGET_S, 0.0)
    assert est.margin == 0.0
    xy, v, _ = est.update(0.0, [[1.0, 2.0]], [3])
    xy, v, _ = est.update(0.25, [[1.25, 2.0]], [3])
    assert xy.tolist() == [[1.25, 2.0]] and np.allclose(v, [[1.0, 0.0]])
    assert VelocityEstimator(position_noise=0.05).margin == pytest.approx(MARGIN_SIGMAS * 0.05)
    with pytest.raises(ValueError, match="position_noise"):
        VelocityEstimator(position_noise=-0.1)


def test_a_noisy_sensor_widens_every_pedestrian_by_the_margin():
    cfg = EnvConfig(num_humans=8, position_noise=0.05, miss_rate=0.3)
    scenario = circle_crossing(cfg, case_rng("val", 3))
    scenario = dataclasses.replace(scenario, human_radii=np.linspace(0.2, 0.4, 8))  # a wrong mapping would show
    world = World(cfg, scenario)
    widened = 0
    for _ in range(8):
        humans, ids = world.observe()
        person = {int(t): i for i, t in enumerate(world.sensor.track_id)}  # track id -> pedestrian
        r = world.human_radii[[person[int(i)] for i in ids]]
        np.testing.assert_allclose(humans[:, 4], r + MARGIN_SIGMAS * 0.05)  # detected and coasted alike
        widened += len(ids)
        world.step(0.0, 0.5, False)
    assert widened > 8


# -- evaluation with a sensor ---------------------------------------------------------------------------------
@pytest.mark.parametrize("world_set", [{"sensor_range": 3.0, "fov": 180.0, "occlusion": True, "position_noise": 0.05,
                                        "miss_rate": 0.1}, {"sensor_range": 1e-3}])
def test_batched_episodes_with_a_sensor_are_the_one_at_a_time_episodes(world_set):
    torch.set_num_threads(1)
    planner = _load_trained("l2b_sarl", 0.2, None, world_set)  # the deployed robot, with response tracking
    cfg = episode_env(planner, 10)
    assert not cfg.ideal_sensor and planner.env_cfg.ideal_sensor  # the sensor is the world's, not the planner's
    cases = [0, 1, 2, 3, 4]
    for k, world in zip(cases, run_batch(planner, cfg, cases, "val", crowd_cost=True, size=5)):
        ref = run_case(planner, cfg, k, "val", crowd_cost=True)
        a, b = dataclasses.asdict(world.metrics), dataclasses.asdict(ref.metrics)
        a.pop("trajectory"), b.pop("trajectory")
        assert a == b, k
        assert np.array_equal(world.robot_pos, ref.robot_pos)


def test_gym_env_with_a_sensor_marks_the_detections():
    env = CrowdNavEnv(EnvConfig(num_humans=10, sensor_range=3.0))
    obs, _ = env.reset(options={"stream": "val", "case": 0})
    assert env.observation_space.contains(obs)
    m = int(obs["observed"].sum())
    assert obs["observed"][:m].all() and not obs["humans"][m:].any()
    d = np.hypot(*(obs["humans"][:m, :2] - obs["robot"][:2]).T)
    assert (d <= 3.0).all() and m < 10


# -- bad values -------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("key,value,says", [("sensor_range", -1.0, "0 or inf = unlimited"), ("fov", 0.0, "(0, 360]"),
                                            ("fov", 400.0, "(0, 360]"), ("miss_rate", 1.0, "[0, 1)"),
                                            ("miss_rate", -0.1, "[0, 1)"), ("position_noise", -0.1, ">= 0"),
                                            ("occlusion", "yes", "true or false"),
                                            ("sensor_range", float("nan"), ">= 0")])
def test_bad_sensing_values_give_one_clear_line(key, value, says):
    with pytest.raises(ValueError) as err:
        EnvConfig(**{key: value})
    msg = str(err.value)
    assert "\n" not in msg and msg.startswith(f"{key}=") and says in msg


def test_eval_cli_takes_sensing_keys_for_every_policy(tmp_path, capsys):
    from l2b_nav.__main__ import main

    for policy in ("orca", "sarl"):
        out = tmp_path / f"{policy}.json"
        assert main(["eval", "--policy", policy, "--humans", "5", "--cases", "2", "--stream", "val", "--workers", "1",
                     "--env-set", "sensor_range=4", "miss_rate=0.1", "--json", str(out)]) == 0
        assert out.exists()
    assert main(["eval", "--policy", "sarl", "--cases", "1", "--env-set", "fov=0"]) == 2
    assert "fov=0 is invalid" in capsys.readouterr().err
