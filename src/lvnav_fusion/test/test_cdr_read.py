"""ekf_node's direct decoders (``ros.cdr_read``, issue 15 latency) return what rosbags'
decoder returns for Imu, NavSatFix and JointState messages of every shape, and leave
odd bytes to rosbags (which then raises or decodes as before)."""

import numpy as np
import pytest

from lvnav_fusion.ros import cdr_read
from lvnav_fusion.ros.adapters import deserialize, serialize
from lvnav_fusion.ros.cdr_read import _store

FRAMES = ['', 'imu', 'gps', 'base_link', 'ü-frame', 'x' * 61, 'ab', 'abc']


def _types():
    return _store().types


def _header(T, rng, k):
    return T['std_msgs/msg/Header'](stamp=T['builtin_interfaces/msg/Time'](
        sec=int(rng.integers(-2**31, 2**31)), nanosec=int(rng.integers(0, 10**9))),
        frame_id=FRAMES[k % len(FRAMES)])


def _floats(rng, n, k):
    v = rng.normal(size=n) * 10.0 ** rng.integers(-8, 8)
    if k % 5 == 0:
        v[rng.integers(0, n)] = rng.choice([np.nan, np.inf, -np.inf, -1.0])
    return v


def _imu(T, rng, k):
    V, Q = T['geometry_msgs/msg/Vector3'], T['geometry_msgs/msg/Quaternion']
    return T['sensor_msgs/msg/Imu'](
        header=_header(T, rng, k), orientation=Q(*_floats(rng, 4, k)),
        orientation_covariance=_floats(rng, 9, k), angular_velocity=V(*_floats(rng, 3, k)),
        angular_velocity_covariance=_floats(rng, 9, k + 1),
        linear_acceleration=V(*_floats(rng, 3, k)),
        linear_acceleration_covariance=_floats(rng, 9, k + 2))


def _fix(T, rng, k):
    lat, lon, alt = _floats(rng, 3, k)
    return T['sensor_msgs/msg/NavSatFix'](
        header=_header(T, rng, k),
        status=T['sensor_msgs/msg/NavSatStatus'](status=int(rng.integers(-2, 3)),
                                                 service=int(rng.integers(0, 2**16))),
        latitude=lat, longitude=lon, altitude=alt, position_covariance=_floats(rng, 9, k),
        position_covariance_type=int(rng.integers(0, 256)))


def _joints(T, rng, k):
    n = int(rng.integers(0, 4))
    names = [FRAMES[(k + i) % len(FRAMES)] for i in range(n)]
    sizes = [int(rng.choice([0, n, rng.integers(0, 5)])) for _ in range(3)]
    return T['sensor_msgs/msg/JointState'](
        header=_header(T, rng, k), name=names,
        position=_floats(rng, sizes[0], k) if sizes[0] else np.zeros(0),
        velocity=_floats(rng, sizes[1], k) if sizes[1] else np.zeros(0),
        effort=_floats(rng, sizes[2], k) if sizes[2] else np.zeros(0))


def _same(got, want) -> bool:
    """Field by field, arrays by value (NaN equal to NaN), types included."""
    if type(got) is not type(want):
        return False
    if isinstance(want, np.ndarray):
        return got.dtype == want.dtype and np.array_equal(got, want, equal_nan=True)
    if isinstance(want, float):
        return repr(got) == repr(want)
    if hasattr(want, '__dataclass_fields__'):
        return all(_same(getattr(got, f), getattr(want, f)) for f in want.__dataclass_fields__
                   if f != '__msgtype__' and not f.isupper())
    if isinstance(want, list):
        return len(got) == len(want) and all(map(_same, got, want))
    return got == want


def _rosbags(data, msgtype):
    try:
        return _store().deserialize_cdr(bytes(data), msgtype)
    except Exception as exc:
        return type(exc)


@pytest.mark.parametrize(('msgtype', 'make'), [
    ('sensor_msgs/msg/Imu', _imu), ('sensor_msgs/msg/NavSatFix', _fix),
    ('sensor_msgs/msg/JointState', _joints)])
def test_direct_decoders_return_what_rosbags_decodes_and_leave_odd_bytes_to_it(msgtype, make):
    T = _types()
    rng = np.random.default_rng(15)
    for k in range(300):
        data = serialize(make(T, rng, k))
        direct = cdr_read.decode(data, msgtype)
        assert direct is not None, (k, data)
        assert _same(direct, _store().deserialize_cdr(data, msgtype)), k
        for odd in (data[:-1], data + b'\x00' * 8, data[:20], b'\x00\x00' + data[2:],
                    data[:16] + b'\xff' + data[17:]):
            assert cdr_read.decode(odd, msgtype) is None or _same(
                cdr_read.decode(odd, msgtype), _rosbags(odd, msgtype)), (k, odd)
            try:
                result = deserialize(odd, msgtype)
            except Exception as exc:
                result = type(exc)
            want = _rosbags(odd, msgtype)
            assert result is want if isinstance(want, type) else _same(result, want)
