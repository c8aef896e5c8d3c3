"""The faster per-message code of ekf_node (issue 15, latency) gives the same answers as
the code it replaced: the covariance check as numpy's rule, the ENU conversions at a
cached datum bit for bit, the TF bytes as rosbags' serializer; and the paced garbage
collector collects cycles when due, and only then; the sensor-errors and /diagnostics
bytes are rosbags' CDR."""

import gc
import math

import numpy as np
import pytest

from lvnav_fusion.estimator.fusion import FusionCore
from lvnav_fusion.estimator.odom_frame import Pose2
from lvnav_fusion.ros.adapters import (
    deserialize,
    diagnostics_cdr,
    diagnostics_message,
    sensor_errors_cdr,
    sensor_errors_message,
    serialize,
)
from lvnav_fusion.ros.node_diagnostics import NodeDiagnostics
from lvnav_fusion.ros.pacing import IdleGc
from lvnav_fusion.ros.tf import tf_message_cdr
from lvnav_sim import frames
from lvnav_sim.config import load_config
from lvnav_sim.ros.adapters import covariance_problem, flat_covariance_problem


def _numpy_rule(cov):
    """The check as it was written with numpy (lvnav_sim.ros.adapters before issue 15)."""
    cov = np.asarray(cov, dtype=float)
    if not np.all(np.isfinite(cov)):
        return 'covariance_not_finite'
    if not np.allclose(cov, cov.T, rtol=1e-9, atol=1e-12):
        return 'covariance_asymmetric'
    if np.any(np.diag(cov) < 0.0):
        return 'covariance_negative_variance'
    return None


def _matrices():
    rng = np.random.default_rng(15)
    for n in (2, 3, 6):
        for _ in range(300):
            a = rng.normal(size=(n, n)) * 10.0 ** rng.integers(-14, 7)
            cov = a @ a.T
            i, j = rng.integers(0, n, size=2)
            kind = rng.integers(0, 6)
            if kind == 1:      # asymmetric near the tolerance, either side of it
                cov[i, j] += (1.0 + rng.normal(0.0, 1e-3)) * (1e-12 + 1e-9 * abs(cov[j, i]))
            elif kind == 2:
                cov[i, i] = -abs(cov[i, i]) - 1e-30
            elif kind == 3:
                cov[i, j] = rng.choice([np.nan, np.inf, -np.inf])
            elif kind == 4:
                cov[i, j] = cov[j, i] = 0.0
            yield cov


def test_covariance_check_gives_numpys_answer_on_3600_matrices():
    found = {}
    for cov in _matrices():
        want = _numpy_rule(cov)
        assert covariance_problem(cov) == want, cov
        assert covariance_problem(cov.tolist()) == want
        found[want] = found.get(want, 0) + 1
    assert set(found) == {None, 'covariance_not_finite', 'covariance_asymmetric',
                          'covariance_negative_variance'}, found


def test_flat_covariance_check_of_a_message_field_gives_numpys_answer():
    """ekf_node checks a message's covariance as its n * n floats (ros/inputs.py)."""
    found = set()
    for cov in _matrices():
        want = _numpy_rule(cov)
        assert flat_covariance_problem(cov.ravel().tolist(), len(cov)) == want, cov
        found.add(want)
    assert len(found) == 4
    edge = 1.0000000005e-12          # within 1e-12 + 1e-9 |edge| of 0, not within 1e-12
    for cov in ([[1.0, 0.0], [edge, 1.0]], [[1.0, edge], [0.0, 1.0]],
                [[2.0, 1e6], [1e6 * (1 + 1.0000000005e-9), 2.0]], [[-0.0]], [[-1e-300]],
                [[1.0, 0.0, 0.0], [0.0, np.nan, 0.0], [0.0, 0.0, 1.0]]):
        want = _numpy_rule(cov)
        assert flat_covariance_problem(np.ravel(cov).tolist(), len(cov)) == want, cov
        assert covariance_problem(cov) == want, cov
    assert flat_covariance_problem([], 0) is None
    with pytest.raises(ValueError, match='square matrix'):
        covariance_problem(np.zeros((2, 3)))


@pytest.mark.parametrize('datum', [(37.4275, -122.1697, 30.0), (-33.9, 151.2, 0.0),
                                   (89.9, 10.0, -20.0)])
def test_enu_conversions_at_a_cached_datum_are_the_uncached_formula_bit_for_bit(datum):
    rng = np.random.default_rng(4)
    rot = frames._enu_rotation(datum[0], datum[1])
    ecef0 = frames.ecef_from_geodetic(*datum)
    for _ in range(200):
        lat = datum[0] + rng.normal(0.0, 0.05)
        lon = datum[1] + rng.normal(0.0, 0.05)
        h = datum[2] + rng.normal(0.0, 50.0)
        want = (frames.ecef_from_geodetic(lat, lon, h) - ecef0) @ rot.T
        got = frames.enu_from_geodetic(np.float64(lat), lon, h, *datum)     # numpy's path
        assert got.tobytes() == want.tobytes()
        one = frames.enu_from_geodetic(lat, lon, h, *datum)    # floats: sums, not OpenBLAS
        assert type(lat) is float and one.shape == (3,)
        np.testing.assert_allclose(one, want, rtol=0.0, atol=8 * np.spacing(np.abs(want)).max())
        e, n, u = rng.normal(0.0, 5000.0, size=3)
        enu = np.stack([np.asarray(e), np.asarray(n), np.asarray(u)], axis=-1)
        back = frames.geodetic_from_enu(e, n, u, *datum)
        ref = frames.geodetic_from_ecef(enu @ rot + ecef0)
        assert [np.asarray(v).tobytes() for v in back] == [np.asarray(v).tobytes() for v in ref]


@pytest.mark.parametrize('datum', [(37.4275, -122.1697, 30.0), (-33.9, 151.2, 0.0),
                                   (89.9, 10.0, -20.0), (0.0, 180.0, 0.0)])
def test_geodetic_of_one_point_in_floats_is_the_numpy_conversion_bit_for_bit(datum):
    rng = np.random.default_rng(5)
    points = [(float(e), float(n), float(u)) for e, n, u in
              rng.normal(0.0, [5000.0, 5000.0, 100.0], size=(300, 3))]
    points += [(0.0, 0.0, 0.0), (-0.0, 1e-9, -1e-9), (1e5, -1e5, 8848.0)]
    for e, n, u in points:
        got = frames.geodetic_from_enu(e, n, u, *datum)           # Python floats
        assert all(type(v) is float for v in got)
        want = frames.geodetic_from_enu(np.float64(e), n, u, *datum)   # the numpy path
        assert [float(v) for v in got] == [float(v) for v in want], (e, n, u)
        assert np.array(got).tobytes() == np.array([float(v) for v in want]).tobytes()


def test_tf_bytes_from_the_cached_layout_are_rosbags_cdr_for_any_frame_names():
    poses = [Pose2(1.5, -2.25, 3.0), Pose2(-1e6, 1e-9, -math.pi)]
    for names in (('map', 'odom', 'base_link'), ('m', 'od', 'a_much_longer_base_frame'),
                  ('world', 'odom_x', 'b')):
        transforms = [(-3_000_000_001, names[0], names[1], poses[0]),
                      (12_345_678_901, names[1], names[2], poses[1])]
        data = tf_message_cdr(transforms)
        msg = deserialize(data, 'tf2_msgs/msg/TFMessage')
        assert serialize(msg) == data
        got = [(t.header.stamp.sec, t.header.stamp.nanosec, t.header.frame_id,
                t.child_frame_id, t.transform.translation.x) for t in msg.transforms]
        assert got == [(-4, 999_999_999, names[0], names[1], 1.5),
                       (12, 345_678_901, names[1], names[2], -1e6)]


@pytest.mark.parametrize('preset', ['sa-on', 'sa-off', 'dgps'])
def test_sensor_errors_and_diagnostics_bytes_are_rosbags_cdr(preset):
    cfg = load_config(preset)
    core = FusionCore(cfg)
    core.reject('gps', 'no_fix')
    waiting = NodeDiagnostics().cdr(core, 5, {'gc_collections': '1,0,0'})
    assert serialize(deserialize(waiting, 'diagnostic_msgs/msg/DiagnosticArray')) == waiting
    rng = np.random.default_rng(7)
    A = rng.normal(size=(core.model.n, core.model.n))
    core.initialize(12.5, rng.normal(size=core.model.n), A @ A.T)
    est = core.estimate()
    t_ns = 12_500_000_001
    assert sensor_errors_cdr(est, t_ns) == serialize(sensor_errors_message(est, t_ns))
    extra = {'latency_p50_ms': 0.123456789123, 'waiting_for': 'a heading (compass)'}
    args = (core.summary(), t_ns, True, est, extra)
    assert diagnostics_cdr(*args) == serialize(diagnostics_message(*args))
    book = NodeDiagnostics()
    book.latency(0.001)
    data = book.cdr(core, t_ns)
    msg = deserialize(data, 'diagnostic_msgs/msg/DiagnosticArray')
    assert serialize(msg) == data
    health = {kv.key: kv.value for kv in msg.status[-1].values}
    assert float(health['latency_p99_ms']) == pytest.approx(1.0)


def _rosbags(data, msgtype='geometry_msgs/msg/Vector3Stamped'):
    from lvnav_sim.bagio import jazzy_typestore

    try:
        return jazzy_typestore().deserialize_cdr(bytes(data), msgtype)
    except Exception as exc:  # the error the node counts as 'undecodable'
        return type(exc)


def test_gyro_messages_decode_as_rosbags_decodes_them_and_odd_bytes_fall_back_to_it():
    from lvnav_fusion.ros import adapters
    from lvnav_sim.bagio import jazzy_typestore

    T = jazzy_typestore().types
    rng = np.random.default_rng(3)
    frames_ = ['', 'imu', 'base_link', 'gyro_0', 'ü-frame', 'x' * 61]
    fast = 0
    for k in range(400):
        msg = T['geometry_msgs/msg/Vector3Stamped'](
            header=T['std_msgs/msg/Header'](stamp=T['builtin_interfaces/msg/Time'](
                sec=int(rng.integers(-2**31, 2**31)), nanosec=int(rng.integers(0, 10**9))),
                frame_id=frames_[k % len(frames_)]),
            vector=T['geometry_msgs/msg/Vector3'](
                x=float(rng.normal()), y=float('nan') if k % 7 == 0 else float(rng.normal()),
                z=float(rng.normal() * 1e3)))
        data = serialize(msg)
        fast += adapters._vector3_stamped(data) is not None
        got = deserialize(data, 'geometry_msgs/msg/Vector3Stamped')
        want = _rosbags(data)
        assert (got.header, got.vector.x, got.vector.z) == (want.header, want.vector.x,
                                                            want.vector.z)
        assert math.isnan(got.vector.y) == math.isnan(want.vector.y)
        for odd in (data[:-1], data + b'\x00' * 3, data + b'\x00' * 8, data[:30],
                    b'\x00\x00' + data[2:], data[:16] + b'\xff' + data[17:]):
            assert adapters._vector3_stamped(odd) is None
            try:
                result = deserialize(odd, 'geometry_msgs/msg/Vector3Stamped')
            except Exception as exc:
                result = type(exc)
            assert repr(result) == repr(_rosbags(odd))     # NaN-safe
    assert fast == 400


class _Cycle:
    def __init__(self):
        self.me = self


@pytest.fixture
def paced_gc():
    pacer = IdleGc(idle_factor=3)
    was_enabled = gc.isenabled()
    pacer.start()
    yield pacer
    pacer.stop()
    gc.unfreeze()
    if not was_enabled:
        gc.disable()


def test_paced_gc_collects_cycles_after_a_publish_when_due_and_not_before(paced_gc):
    import weakref

    assert not gc.isenabled()
    t0 = paced_gc.thresholds[0]
    gc.collect()
    probe = _Cycle()
    ref = weakref.ref(probe)
    del probe                                   # a cycle: only the collector frees it
    keep = []                                   # live containers raise the count
    while gc.get_count()[0] < t0 - 20:          # below the threshold: nothing collected
        assert paced_gc.after_message(published=True) is None
        keep.append([])
    assert ref() is not None
    while gc.get_count()[0] < 3 * t0 - 20:      # without a publish: only at 3x
        assert paced_gc.after_message(published=False) is None
        keep.append([])
    keep.extend([] for _ in range(40))           # past 3x the threshold
    assert paced_gc.after_message(published=False) == 0
    assert ref() is None                        # the cycle was freed
    assert sum(paced_gc.collections) == 1


def test_paced_gc_does_nothing_until_started():
    pacer = IdleGc()
    assert pacer.after_message(published=True) is None
