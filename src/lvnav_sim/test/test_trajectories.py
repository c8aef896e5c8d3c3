"""Truth trajectories: the thesis's manoeuvres have their stated sizes, every kind is
kinematically consistent (dx/dt = V sin Theta, dy/dt = V cos Theta, dTheta/dt = omega,
ds/dt = V), and route following stays on the road map with plausible speeds and turn rates."""

import math

import numpy as np
import pytest

from lvnav_sim.config import load_config
from lvnav_sim.resources import map_path
from lvnav_sim.trajectories import (
    RouteTrajectory,
    StraightTrajectory,
    TrajectoryError,
    lane_change,
    make_trajectory,
    turn,
    wander,
)

MAP = map_path('west_oakland.osm.bz2')


def _assert_kinematics(traj, t_end: float, dt: float = 0.01, tol: float = 1e-4,
                       allowed_fraction: float = 0.0) -> None:
    """Finite differences over ``dt`` match the stated rates; ``allowed_fraction`` of the
    intervals may straddle a step of yaw rate or acceleration (route corners)."""
    t = np.arange(0.0, t_end, dt)
    s = traj.sample(t)
    mid = 0.5 * (t[1:] + t[:-1])
    m = traj.sample(mid)
    pairs = [(np.diff(s.x) / dt, m.speed * np.sin(m.heading)),
             (np.diff(s.y) / dt, m.speed * np.cos(m.heading)),
             (np.diff(s.heading) / dt, m.yaw_rate), (np.diff(s.distance) / dt, m.speed),
             (np.diff(s.speed) / dt, m.acceleration)]
    for got, want in pairs:
        assert np.mean(np.abs(got - want) > tol) <= allowed_fraction


def test_straight_road_due_north_at_constant_speed():
    s = StraightTrajectory(10.0, 0.0).sample(np.array([0.0, 100.0]))
    np.testing.assert_allclose(s.y, [0.0, 1000.0])
    np.testing.assert_allclose(s.x, 0.0)
    assert np.all(s.heading == 0.0) and np.all(s.yaw_rate == 0.0)


def test_lane_change_moves_3_m_right_in_10_s_at_constant_speed():
    traj = lane_change(10.0, 0.0, 100.0, 10.0, 3.0, 300.0)
    s = traj.sample(np.array([99.9, 100.0, 110.0, 200.0]))
    assert s.x[1] == pytest.approx(0.0, abs=1e-9)
    assert s.x[2] == pytest.approx(3.0, abs=1e-6)
    assert s.x[3] == pytest.approx(3.0, abs=1e-6)
    assert np.all(s.speed == 10.0)
    _assert_kinematics(traj, 130.0)


def test_in_lane_wander_is_30_cm_with_heading_under_0_3_deg():
    traj = wander(10.0, 0.0, 0.3, 60.0, 600.0)
    s = traj.sample(np.arange(0.0, 600.0, 0.1))
    assert np.abs(s.x).max() == pytest.approx(0.3, abs=1e-6)
    assert math.degrees(np.abs(s.heading).max()) < 0.3
    _assert_kinematics(traj, 120.0)


def test_ninety_degree_turn_takes_7_s_with_a_smooth_yaw_rate():
    traj = turn(10.0, 0.0, 600.0, 7.0, math.pi / 2, 1000.0)
    s = traj.sample(np.array([599.0, 600.0, 603.5, 607.0, 700.0]))
    np.testing.assert_allclose(s.heading, [0, 0, math.pi / 4, math.pi / 2, math.pi / 2],
                               atol=1e-12)
    assert s.yaw_rate[2] == pytest.approx(2 * (math.pi / 2) / 7.0)  # peak of the raised cosine
    assert s.yaw_rate[0] == 0.0 and s.yaw_rate[4] == 0.0
    assert s.x[4] > 900.0  # heading East after the turn
    _assert_kinematics(traj, 620.0)


def test_a_manoeuvre_too_fast_for_the_speed_is_refused():
    with pytest.raises(TrajectoryError, match=r'lateral speed .* too large'):
        lane_change(1.0, 0.0, 10.0, 1.0, 3.0, 60.0)


def test_make_trajectory_follows_the_configured_kind():
    for kind in ('straight', 'lane_change', 'wander', 'turn90'):
        cfg = load_config(overrides={'trajectory.kind': kind, 'run.duration_s': 100.0})
        assert len(make_trajectory(cfg).sample(np.arange(0.0, 100.0, 1.0)).x) == 100


def test_route_on_a_synthetic_corner_rounds_it_and_slows_down():
    xy = np.array([[0.0, 0.0], [0.0, 200.0], [200.0, 200.0]])  # North, then a right turn
    traj = RouteTrajectory(xy, 10.0, 2.0, 1.5, 4.0)
    s = traj.sample(np.arange(0.0, traj.end_time_s + 5.0, 0.05))
    assert s.heading[-1] == pytest.approx(math.pi / 2)
    assert np.all(np.abs(s.yaw_rate * s.speed) <= 2.0 + 1e-9)  # lateral acceleration
    assert np.all(np.abs(s.acceleration) <= 1.5 + 1e-9)
    assert s.speed.min() == 0.0 and s.speed[-1] == 0.0  # stops at the end and stays
    assert s.speed[:20].min() == pytest.approx(10.0)  # starts at the nominal speed
    assert traj.length_m == pytest.approx(400.0 - 2 * 4.0 + 4.0 * math.pi / 2, rel=1e-9)
    _assert_kinematics(traj, traj.end_time_s - 1.0, dt=0.01, tol=2e-3, allowed_fraction=0.002)


def test_route_following_on_a_real_map_stays_on_the_roads():
    """West Oakland: a 10-minute drive; every truth point within 2.5 m of a road segment
    (corners cut by at most 2 m, the polyline simplified within 0.5 m)."""
    from lvnav_sim.roadmap import Datum, load_roadmap

    cfg = load_config(preset='default', overrides={'trajectory.map_file': str(MAP)})
    traj = make_trajectory(cfg, np.random.default_rng(3))
    t = np.arange(0.0, 600.0, 1.0)
    s = traj.sample(t)
    roads = load_roadmap(MAP, datum=Datum(cfg['datum.latitude_deg'], cfg['datum.longitude_deg'],
                                          cfg['datum.altitude_m']))
    far = [i for i in range(0, len(t), 10)
           if roads.nearest(float(s.x[i]), float(s.y[i])).distance_m > 2.5]
    assert not far, f'{len(far)} points more than 2.5 m from any road'
    assert s.distance[-1] > 3000.0  # it really drives (~5.5 km at up to 10 m/s)
    assert np.all(s.speed <= 10.0 + 1e-9)
    assert np.all(np.abs(s.yaw_rate * s.speed) <= cfg['trajectory.max_lateral_acceleration_m_s2']
                  + 1e-9)
