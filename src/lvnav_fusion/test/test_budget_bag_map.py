"""``lvnav budget --bag`` with map-matching: the cross-track row along the road's normal
at each nominal point (Eq. 5.30 off the straight road, issue 13).

(a) on a straight road the recorded-drive budget is the preset's (Eq. 5.30 as printed);
(b) around a square block the row turns with the road, so right after a 90-degree turn
the position is known in two dimensions (thesis Section 5.2.1); (c) signs and units of
the row, the map bias and the recorded poses' statistics."""

import math

import numpy as np
import pytest

from lvnav_fusion.analysis.budget import compute, compute_bag, drive_from_bag, snapshot
from lvnav_fusion.analysis.map_rows import PoseTrack, map_rows, road_map_of, road_points
from lvnav_fusion.sensors.map_matching import cross_track_covariance
from lvnav_sim.config import load_config
from lvnav_sim.roadmap import Datum
from lvnav_sim.testing import write_osm

#: map-lane-change, shortened: the 3 m lane change to the right at 100-110 s.
LANE = {'run.duration_s': 200.0, 'trajectory.lane_change_start_s': 100.0}
STATES = ('cross_track', 'along_track', 'heading', 'gyro_bias')


def _datum(cfg) -> Datum:
    return Datum(cfg['datum.latitude_deg'], cfg['datum.longitude_deg'], cfg['datum.altitude_m'])


def _osm(path, datum: Datum, enu_points, closed: bool = False):
    """An OSM file with one residential way through ``enu_points`` (m, ENU at ``datum``)."""
    pts = np.asarray(enu_points, float)
    lat, lon = datum.to_geodetic(pts[:, 0], pts[:, 1])
    nodes = {i + 1: (float(a), float(b)) for i, (a, b) in enumerate(zip(lat, lon, strict=True))}
    refs = list(nodes) + ([1] if closed else [])
    return write_osm(path, nodes, [(10, refs, {'highway': 'residential'})])


def _bag_cfg(path):
    from lvnav_sim.bagio import BagReader
    from lvnav_sim.config import Config

    with BagReader(path) as bag:
        return Config.from_yaml(bag.config_text())


def _simulate(cfg, path):
    from lvnav_sim.sim_cli import simulate_to_bag

    simulate_to_bag(cfg, path)
    return path


@pytest.fixture(scope='module')
def lane_bags(tmp_path_factory):
    """The shortened map-lane-change drive recorded twice: without a map file (the
    presets' straight road) and on an OSM road due North through the origin, its nodes
    listed North to South (driven against the way's order)."""
    tmp = tmp_path_factory.mktemp('lane')
    cfg = load_config(preset='map-lane-change', overrides=LANE)
    osm = _osm(tmp / 'north.osm', _datum(cfg), [(0.0, 4000.0), (0.0, -2000.0)])
    on_map = load_config(preset='map-lane-change',
                         overrides={**LANE, 'trajectory.map_file': str(osm)})
    return _simulate(cfg, tmp / 'plain'), _simulate(on_map, tmp / 'osm')


@pytest.mark.parametrize('which', [0, 1])
@pytest.mark.parametrize('t', [99.5, 120.0, 199.5])
def test_straight_road_recorded_budget_equals_the_preset(lane_bags, which, t):
    """(a) Same drive, schedule (no recorded poses: every step, as the presets) and
    road: the preset's numbers. Before the lane change (99.5 s) only round-off differs
    (the heading back through a quaternion, the road through lat/lon: rel 1e-6 as in
    test_budget_bag). After it (199.5 s) the deterministic map bias differs: the preset
    takes the lateral offset of the filter's nominal, integrated from speed and heading
    on the 0.5 s grid, the bag the recorded truth's offset from the road; the two differ
    by millimetres against a 3 m step (measured: at most 3e-4 of a state's mean square,
    the heading at 150 s; rel 1e-3)."""
    from_bag = snapshot(compute_bag(str(lane_bags[which])), at=t)
    preset = snapshot(compute('map-lane-change', LANE), at=t)
    rel = 1e-6 if t < 100.0 else 1e-3
    for state in STATES:
        assert from_bag['states'][state]['mean_square'] == pytest.approx(
            preset['states'][state]['mean_square'], rel=rel), state
    assert from_bag['superposition'] == preset['superposition']


def test_map_bias_sign_and_unit_on_the_lane_change(lane_bags):
    """(c) The road due North: the row is East (right of travel) on both bags, also when
    the way's nodes run against the travel; after the 3 m lane change to the right the
    map bias (centreline minus nominal along the normal) is -3 m."""
    for bag in lane_bags:
        drive = drive_from_bag(str(bag), _bag_cfg(bag))
        rows = drive.map_rows
        assert rows.measured.all()
        np.testing.assert_allclose(np.cos(rows.road_heading_rad), 1.0, atol=1e-9)
        before, after = drive.t < 100.0, drive.t > 111.0
        np.testing.assert_allclose(rows.dz[before], 0.0, atol=1e-6)
        np.testing.assert_allclose(rows.dz[after], -3.0, atol=1e-6)


def test_recorded_drive_with_map_matching_has_the_group_and_it_helps(lane_bags):
    """Without map-matching the recorded budget has no map row; with it the cross-track
    error is the map's, not GPS's (SA on: tens of m -> about a metre)."""
    off = snapshot(compute_bag(str(lane_bags[1]), {'map_matching.enabled': False}), at=99.5)
    on = snapshot(compute_bag(str(lane_bags[1])), at=99.5)
    assert on['states']['cross_track']['rms'] < 0.2 * off['states']['cross_track']['rms']
    assert on['states']['along_track']['rms'] > 0.5 * off['states']['along_track']['rms']


# --- (b) a square block: the row follows the road round a 90-degree turn ---------------

SQUARE = {'run.duration_s': 120.0, 'trajectory.kind': 'route', 'trajectory.speed_m_s': 10.0,
          'trajectory.corner_radius_max_m': 10.0, 'trajectory.route_min_length_m': 10.0,
          'map_matching.enabled': True, 'gps.outages': []}


@pytest.fixture(scope='module')
def square(tmp_path_factory):
    tmp = tmp_path_factory.mktemp('square')
    base = load_config(preset='sa-on', overrides=SQUARE)
    corners = [(0.0, 0.0), (0.0, 500.0), (500.0, 500.0), (500.0, 0.0)]
    osm = _osm(tmp / 'square.osm', _datum(base), corners, closed=True)
    cfg = load_config(preset='sa-on', overrides={**SQUARE, 'trajectory.map_file': str(osm)})
    bag = _simulate(cfg, tmp / 'bag')
    return bag, cfg


def _first_turn(drive):
    """Start and end (s) of the first 90-degree turn of the drive."""
    dh = np.abs(drive.heading - drive.heading[0])
    start = drive.t[np.argmax(dh > math.radians(1.0))]
    end = drive.t[np.argmax(dh > math.radians(89.0))]
    assert 0.0 < start < end < drive.t[-1] - 20.0
    return float(start), float(end)


def test_row_turns_with_the_road(square):
    """(b) Before the turn the row is across the first leg, after it across the second:
    the other coordinate (the normal turned by the turn's 90 degrees)."""
    bag, cfg = square
    drive = drive_from_bag(str(bag), cfg)
    t0, t1 = _first_turn(drive)
    rows = drive.map_rows
    n = np.stack([np.cos(rows.road_heading_rad), -np.sin(rows.road_heading_rad)], -1)
    k0, k1 = np.searchsorted(drive.t, t0 - 5.0), np.searchsorted(drive.t, t1 + 5.0)
    assert rows.measured[k0] and rows.measured[k1]
    assert abs(n[k0] @ n[k1]) < 1e-6      # the other coordinate (corners via 1e-10 deg)
    for k in (k0, k1):       # right of travel: the travel direction turned clockwise
        v = np.array([math.sin(drive.heading[k]), math.cos(drive.heading[k])])
        assert v[0] * n[k][1] - v[1] * n[k][0] == pytest.approx(-1.0, abs=1e-6)


def test_after_a_turn_the_position_is_known_in_two_dimensions(square):
    """(b) Thesis Section 5.2.1: the map bounds only the cross-track error on a straight
    road, but right after a 90-degree turn the old cross-track axis is the new
    along-track one, so the along-track error drops to the map's level."""
    bag, cfg = square
    drive = drive_from_bag(str(bag), cfg)
    t0, t1 = _first_turn(drive)
    budget = compute_bag(str(bag))
    before = snapshot(budget, at=t0 - 5.0)['states']
    after = snapshot(budget, at=t1 + 5.0)['states']
    assert before['cross_track']['rms'] < 0.2 * before['along_track']['rms']
    assert after['along_track']['rms'] < 0.2 * before['along_track']['rms']


# --- (c) the recorded poses: schedule, R_f, the matcher's error -------------------------

def _straight_cfg():
    return load_config(preset='map-lane-change', overrides=LANE)


def test_road_points_pick_the_road_driven_not_a_crossing_street(tmp_path):
    """A crossing street 1 m away is not the road driven; none within 25 m: no road."""
    cfg = _straight_cfg()
    d = _datum(cfg)
    from lvnav_sim.roadmap import load_roadmap

    osm = tmp_path / 'cross.osm'
    lat, lon = d.to_geodetic(np.array([0.0, 0.0, -300.0, 300.0]),
                             np.array([-300.0, 300.0, 101.0, 101.0]))
    nodes = {i + 1: (float(a), float(b)) for i, (a, b) in enumerate(zip(lat, lon, strict=True))}
    write_osm(osm, nodes, [(1, [1, 2], {'highway': 'primary'}),
                           (2, [3, 4], {'highway': 'primary'})])
    rm = load_roadmap(osm, datum=d)
    rp = road_points(rm, np.array([[2.0, 100.0], [60.0, 0.0]]), np.array([0.0, 0.0]))
    assert list(rp.found) == [True, False]
    assert rp.way_id[0] == 1
    np.testing.assert_allclose(rp.foot[0], [0.0, 100.0], atol=1e-3)


def test_recorded_poses_give_schedule_filter_R_and_matcher_error():
    """Poses every other step, 1 m left of the road, covariance 2 m across / 30 m along:
    half the steps measured, R_f = 4 m^2, the matcher's error across the road 1 m^2
    (the truth is on the centreline, the poses 1 m off it)."""
    cfg = _straight_cfg()
    road, _ = road_map_of(cfg)
    t = np.arange(0.0, 50.0 + 1e-9, 0.5)
    xy = np.stack([np.zeros_like(t), 10.0 * t], -1)
    heading = np.zeros_like(t)
    tp = t[::2]
    poses = PoseTrack(t=tp, xy=np.stack([-np.ones_like(tp), 10.0 * tp], -1),
                      road_heading_rad=np.zeros_like(tp),
                      covariance=np.repeat(cross_track_covariance(0.0, 2.0, 30.0)[None],
                                           tp.size, axis=0))
    rows = map_rows(road, t, xy, heading, 0.5, poses, truth=True)
    assert rows.measured.sum() == tp.size
    assert rows.filter_variance_m2 == pytest.approx(4.0)
    assert rows.matcher_error_m2 == pytest.approx(1.0)
    np.testing.assert_allclose(rows.dz, 0.0, atol=1e-9)
    no_truth = map_rows(road, t, xy, heading, 0.5, poses, truth=False)
    assert no_truth.matcher_error_m2 is None


def test_a_missing_road_map_is_one_clear_error(lane_bags, tmp_path):
    """The bag names a map this machine lacks: one line naming the bag and the file."""
    from lvnav_fusion.analysis.budget import BudgetError

    missing = tmp_path / 'gone.osm'
    with pytest.raises(BudgetError, match=r'map-matching needs the road map of the drive: '
                                          r'.*gone\.osm: no such map file'):
        compute_bag(str(lane_bags[0]), {'trajectory.map_file': str(missing)})
