"""Acceptance on the real Husky bag (issue 12): ``lvnav fuse`` with every input, without
``/fix``, and with the fixes withheld after 60 s (figures: docs/validation.md, "Real
robot: Husky"). The IMU's mount is a parameter of the configuration
(``fusion.gyro.mount_*``, ``fusion.compass.mount_*``: +90 deg about x, -90 deg about z)."""

import math
from pathlib import Path

import numpy as np
import pytest

from lvnav_fusion.cli.fuse import fuse_bag
from lvnav_fusion.ros.mounting import Mount
from lvnav_sim import bagio
from lvnav_sim.config import load_config
from lvnav_sim.frames import enu_from_geodetic
from lvnav_sim.testing import repo_data, stamp_s

pytestmark = pytest.mark.slow        # four passes over a 395 s bag

HUSKY = repo_data('bags', 'husky_gps_imu_odom')
HUSKY_CONFIG = (Path(__file__).resolve().parents[1] / 'lvnav_fusion' / 'config'
                / 'husky_gps_imu_odom.yaml')
#: robot_localization's test of this bag (test_ekf_localization_node_bag1.yaml): its
#: ekf_node on odom twist + IMU orientation and rates, no GPS, ends here in odom (m)
RL_END = (-40.0454, -76.9988)
RL_TOLERANCE_M = 1.0452


def _cfg(**overrides):
    return load_config(None, file=HUSKY_CONFIG, overrides=overrides)


@pytest.fixture(scope='module')
def bag_data():
    """Stamps and values of the three topics (IMU orientation and rates, twist speed,
    fixes in ENU at the first fix)."""
    imu, odo, fix = [], [], []
    with bagio.BagReader(HUSKY) as bag:
        for m in bag.messages():
            msg = bag.deserialize(m.data, m.msgtype)
            t = stamp_s(msg)
            if m.topic == '/imu/data':
                q, w = msg.orientation, msg.angular_velocity
                imu.append((t, q.x, q.y, q.z, q.w, w.x, w.y, w.z))
            elif m.topic == '/fix':
                fix.append((t, msg.latitude, msg.longitude, msg.altitude))
            else:
                odo.append((t, msg.twist.twist.linear.x))
    imu, odo, fix = np.array(imu), np.array(odo), np.array(fix)
    enu = np.asarray(enu_from_geodetic(fix[:, 1], fix[:, 2], fix[:, 3], *fix[0, 1:4]))
    return imu, odo, np.column_stack([fix[:, 0], enu[:, 0], enu[:, 1]])


def test_all_inputs_follow_the_fixes(tmp_path):
    report = fuse_bag(HUSKY, tmp_path / 'all', _cfg())
    assert report['frame'] == 'map'
    assert report['rms_distance_to_fixes_m'] < 2.0                  # 1.65 m
    gps = report['counts']['gps']
    assert gps.get('rejected_gate', 0) < 0.03 * gps['accepted']     # 19 of 940
    for stats in report['innovations'].values():                    # figures in the docs
        assert math.isfinite(stats['mean_nis_per_dim_all_updates'])
        assert math.isfinite(stats['mean_nis_per_dim_accepted'])


def test_without_fix_the_run_starts_at_odoms_origin_and_ends_13_m_from_it(tmp_path):
    """Odometry twist and the IMU's rate: the fixes put the robot 13.45 m from its start
    at the end; dead reckoning from the origin of odom ends 13.4 m from it."""
    report = fuse_bag(HUSKY, tmp_path / 'odom', _cfg(), inputs=['gyro', 'speed'])
    assert report['frame'] == 'odom'
    end = report['final_position_m']
    assert abs(math.hypot(*end) - 13.45) < 1.5


def test_robot_localizations_end_is_the_odometry_along_the_mounted_imu_yaw(bag_data):
    """What robot_localization's -40.05, -77.00 is: the twist speed integrated along the
    yaw of the IMU's orientation taken through the same mount (its
    base_link -> imu_link), within its test's 1.05 m. That yaw is the IMU's magnetic
    heading, 20 degrees off the integrated gyro over the drive."""
    imu, odo, _ = bag_data
    mount = Mount.from_config(_cfg(), 'compass')
    yaw = np.unwrap([_yaw(mount.base_orientation(tuple(q))) for q in imu[:, 1:5]])
    y = np.interp(odo[:, 0], imu[:, 0], yaw)
    dt = np.diff(odo[:, 0], prepend=odo[0, 0])
    end = (np.sum(odo[:, 1] * np.cos(y) * dt), np.sum(odo[:, 1] * np.sin(y) * dt))
    assert math.dist(end, RL_END) < RL_TOLERANCE_M


def _yaw(q):
    x, y, z, w = q
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def test_without_fix_with_the_imu_orientation_lvnav_ends_between(tmp_path):
    """With the IMU's orientation as a compass too (its bias a state), lvnav's end lies
    24 m from robot_localization's: the filter weighs the magnetic heading against the
    gyro instead of taking it as the truth."""
    report = fuse_bag(HUSKY, tmp_path / 'odom_compass', _cfg(**{'compass.enabled': True}),
                      inputs=['gyro', 'speed', 'compass'])
    assert report['frame'] == 'odom'
    assert report['counts']['compass']['accepted'] > 11_000
    end = report['final_position_m']
    assert 10.0 < math.dist(end, RL_END) < 40.0


def test_fixes_withheld_after_60_s_beat_a_naive_integration(tmp_path, bag_data):
    report = fuse_bag(HUSKY, tmp_path / 'dr', _cfg(), gps_until_s=60.0)
    points = report['dead_reckoning_checkpoints']
    assert [p['after_s'] for p in points] == [30.0, 60.0, 120.0]
    naive = _naive_distances(bag_data, 60.0, (30.0, 60.0, 120.0))
    for p in points:
        assert p['distance_m'] < 3.0 * p['sigma_m']          # inside its own 3 sigma
    assert points[1]['distance_m'] < naive[1] and points[2]['distance_m'] < naive[2]


def _naive_distances(bag_data, cut_s, after_s):
    """Speed and the mounted IMU yaw rate integrated from the last fix before ``cut_s``
    (after the first message), heading the course over the last 5 m of fixes."""
    imu, odo, fix = bag_data
    t0 = min(imu[0, 0], odo[0, 0], fix[0, 0])
    i = int(np.searchsorted(fix[:, 0], t0 + cut_s)) - 1
    j = i
    while j > 0 and math.dist(fix[i, 1:], fix[j, 1:]) < 5.0:
        j -= 1
    yaw0 = math.atan2(fix[i, 2] - fix[j, 2], fix[i, 1] - fix[j, 1])
    mount = Mount.from_config(_cfg(), 'gyro')
    rate = np.array([mount.rate_in_base(*w)[2] for w in imu[:, 5:8]])
    ts = np.arange(fix[i, 0], fix[-1, 0], 0.01)
    yaw = yaw0 + np.concatenate([[0.0], np.cumsum(np.interp(ts, imu[:, 0], rate)[:-1] * 0.01)])
    v = np.interp(ts, odo[:, 0], odo[:, 1])
    x = fix[i, 1] + np.concatenate([[0.0], np.cumsum(v[:-1] * np.cos(yaw[:-1]) * 0.01)])
    y = fix[i, 2] + np.concatenate([[0.0], np.cumsum(v[:-1] * np.sin(yaw[:-1]) * 0.01)])
    withheld = fix[fix[:, 0] >= t0 + cut_s]
    out = []
    for dt in after_s:
        k = int(np.searchsorted(withheld[:, 0], withheld[0, 0] + dt))
        t, e, n = withheld[k]
        out.append(math.hypot(np.interp(t, ts, x) - e, np.interp(t, ts, y) - n))
    return out
