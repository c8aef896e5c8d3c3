"""Messages <-> records: the directly encoded Odometry equals rosbags' CDR; inputs parse
with the frame conventions; bad messages are refused with their reason."""

import numpy as np
import pytest

from lvnav_fusion.errors import InputRejectedError
from lvnav_fusion.estimator.fusion import FusionCore
from lvnav_fusion.ros.adapters import (
    deserialize,
    finite_estimate,
    odometry_cdr,
    odometry_message,
    sensor_error_values,
    serialize,
    to_measurement,
)
from lvnav_sim.bagio import jazzy_typestore
from lvnav_sim.config import load_config
from lvnav_sim.frames import geodetic_from_enu, quaternion_from_heading

T = jazzy_typestore().types


def _estimate(preset='sa-on'):
    cfg = load_config(preset)
    core = FusionCore(cfg)
    rng = np.random.default_rng(2)
    x = rng.normal(size=core.model.n)
    A = rng.normal(size=(core.model.n, core.model.n))
    core.initialize(1234.567891234, x, A @ A.T)
    return core.estimate()


def test_direct_odometry_encoding_equals_rosbags_serialization():
    est = _estimate()
    assert odometry_cdr(est) == serialize(odometry_message(est))


@pytest.mark.parametrize('theta', [0.0, np.pi / 2, -np.pi / 2, np.pi, -np.pi, 3.0 * np.pi,
                                   np.nextafter(np.pi, 0.0), np.nextafter(-np.pi, 0.0),
                                   -7.25, 1e-17, 123.456])
def test_compiled_odometry_fields_equal_the_python_floats_bit_for_bit(theta):
    """The compiled fields (``ros.odometry_values``) are rosbags' bytes of the message
    built from Python floats, headings at the wrap's ends included."""
    est = _estimate()
    est.x[est.names.index('theta')] = theta
    assert odometry_cdr(est, 42, 'odom', 'base_footprint') == serialize(
        odometry_message(est, 42, 'odom', 'base_footprint'))


@pytest.mark.parametrize('where', ['x', 'P'])
@pytest.mark.parametrize('bad', [np.nan, np.inf, -np.inf])
def test_an_estimate_with_a_value_not_finite_anywhere_is_not_finite(where, bad):
    """``finite_estimate`` looks at every entry, not only those the odometry carries."""
    est = _estimate()
    assert finite_estimate(est)
    i = est.names.index('gps_lambda_x')        # (an entry the odometry does not carry)
    if where == 'x':
        est.x[i] = bad
    else:
        est.P[i, 0] = bad
    assert odometry_cdr(est) is not None and not finite_estimate(est)


@pytest.mark.parametrize('where', ['x', 'P'])
@pytest.mark.parametrize('bad', [np.nan, np.inf])
def test_direct_odometry_encoding_refuses_a_value_it_carries_that_is_not_finite(where, bad):
    est = _estimate()
    i = est.names.index('py')
    if where == 'x':
        est.x[i] = bad
    else:
        est.P[i, est.names.index('theta')] = bad
    assert odometry_cdr(est) is None


def test_odometry_yaw_follows_rep_103_and_twist_is_the_bias_corrected_rate():
    est = _estimate()
    msg = deserialize(odometry_cdr(est), 'nav_msgs/msg/Odometry')
    q = msg.pose.pose.orientation
    expected = quaternion_from_heading(est.get('theta'))
    np.testing.assert_allclose([q.x, q.y, q.z, q.w], expected)
    assert msg.twist.twist.angular.z == pytest.approx(-(est.omega - est.get('gyro_bias')))
    assert msg.pose.covariance[35] == pytest.approx(est.std('theta') ** 2)


def test_dgps_sensor_error_sums_both_bias_states():
    est = _estimate('dgps')
    i = est.names.index
    vals = sensor_error_values(est)
    assert vals['gps_bias_east_m'] == pytest.approx(est.x[i('gps_lambda_x')]
                                                    + est.x[i('gps_xi_x')])


def _fix(lat, lon, status=0, cov_type=0, cov=None):
    Time, Header = T['builtin_interfaces/msg/Time'], T['std_msgs/msg/Header']
    return T['sensor_msgs/msg/NavSatFix'](
        header=Header(stamp=Time(sec=10, nanosec=500_000_000), frame_id='gps'),
        status=T['sensor_msgs/msg/NavSatStatus'](status=status, service=1),
        latitude=lat, longitude=lon, altitude=30.0,
        position_covariance=np.array(cov or [0.0] * 9), position_covariance_type=cov_type)


def test_a_fix_becomes_enu_metres_at_the_datum():
    cfg = load_config()
    lat, lon, _ = geodetic_from_enu(12.0, -7.0, 0.0, 37.4275, -122.1697, 30.0)
    m = to_measurement('gps', _fix(float(lat), float(lon)), cfg)
    assert m.stamp == pytest.approx(10.5)
    np.testing.assert_allclose(m.value, [12.0, -7.0], atol=1e-6)
    assert m.cov is None                     # fusion.gps.covariance = model


@pytest.mark.parametrize('kwargs, reason, text', [
    ({'lat': 37.0, 'lon': -122.0, 'status': -1}, 'no_fix', 'no fix'),
    ({'lat': 95.0, 'lon': -122.0}, 'invalid', 'impossible latitude'),
    ({'lat': float('nan'), 'lon': -122.0}, 'invalid', 'non-finite'),
    ({'lat': 37.0, 'lon': -122.0, 'cov_type': 2, 'cov': [1, 2, 0, 0, 1, 0, 0, 0, 1]},
     'bad_covariance', 'not symmetric'),
    ({'lat': 37.0, 'lon': -122.0, 'cov_type': 2, 'cov': [-1, 0, 0, 0, 1, 0, 0, 0, 1]},
     'bad_covariance', 'negative variance'),
])
def test_bad_fixes_are_refused_with_their_reason(kwargs, reason, text):
    with pytest.raises(InputRejectedError, match=text) as info:
        to_measurement('gps', _fix(**kwargs), load_config())
    assert info.value.reason == reason


def test_imu_yaw_rate_uses_the_configured_up_axis_and_turns_ccw_into_clockwise():
    cfg = load_config(overrides={'fusion.gyro.source': 'imu', 'fusion.gyro.imu_axis': '-y'})
    Vec = T['geometry_msgs/msg/Vector3']
    msg = T['sensor_msgs/msg/Imu'](
        header=T['std_msgs/msg/Header'](stamp=T['builtin_interfaces/msg/Time'](sec=1,
                                                                             nanosec=0),
                                        frame_id='imu'),
        orientation=T['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.0, w=1.0),
        orientation_covariance=np.zeros(9), angular_velocity=Vec(x=0.0, y=0.3, z=0.0),
        angular_velocity_covariance=np.zeros(9), linear_acceleration=Vec(x=0.0, y=0.0, z=0.0),
        linear_acceleration_covariance=np.zeros(9))
    m = to_measurement('gyro_imu', msg, cfg)
    assert m.value[0] == pytest.approx(0.3)     # -y up: CCW rate -0.3 -> clockwise +0.3
