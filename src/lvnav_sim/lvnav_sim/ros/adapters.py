"""Simulator streams -> the ROS messages of docs/contracts.md, as CDR bytes (no rclpy).

One mapping, two users: ``lvnav simulate`` writes these bytes into a bag and ``sim_node``
publishes the same bytes (``Publisher.publish`` takes serialized messages). Messages of
a fixed size (everything but the DiagnosticArray) are encoded column-wise: a numpy
structured array with the exact little-endian CDR layout (XCDR1 alignment relative to
the end of the 4-byte encapsulation header), so an hour of sensors encodes in a few tens
of milliseconds. The tests check every layout byte for byte against rosbags' serializer.

Conventions (REP-103/105, docs/contracts.md):

- ``map`` is ENU at the datum; ``base_link`` x forward, z up; yaw = pi/2 - Theta;
  ``angular_velocity.z = -omega`` (thesis heading rate is clockwise positive).
- Stamps are sim time: ``sec``/``nanosec`` of the sample time.
- Covariances say what the model knows a priori: GPS fixes carry the stationary bias
  variance plus the white-noise variance per horizontal axis (``COVARIANCE_TYPE_DIAGONAL_KNOWN``;
  the error is time-correlated, which a covariance cannot say); the altitude is not
  simulated (the altitude of the map plane at the fix) and gets variance ``UNMEASURED``.
  Heading messages carry the model's total a-priori heading error variance for yaw and
  ``UNMEASURED`` for roll and pitch. ``-1`` in element 0 marks absent quantities (REP-145
  style, as sensor_msgs/Imu documents).
"""

from __future__ import annotations

import math
import struct
from collections.abc import Iterable
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from lvnav_sim.frames import heading_to_yaw
from lvnav_sim.sensors import PULSE_WRAP

__all__ = [
    'COVARIANCE_PROBLEMS',
    'TOPICS',
    'UNMEASURED',
    'EncodedStream',
    'Layout',
    'covariance_problem',
    'encode_chunk',
    'encode_clock',
    'flat_covariance_problem',
    'merge_time_order',
]

UNMEASURED = 1.0e6  # variance given to quantities the simulator does not measure
NAVSAT_STATUS_FIX, NAVSAT_STATUS_SBAS_FIX = 0, 1
NAVSAT_SERVICE_GPS = 1
COVARIANCE_TYPE_DIAGONAL_KNOWN = 2

# topic -> (message type, frame_id)
TOPICS: dict[str, tuple[str, str]] = {
    '/lvnav/gyro/volts': ('geometry_msgs/msg/Vector3Stamped', 'base_link'),
    '/lvnav/gyro/imu': ('sensor_msgs/msg/Imu', 'base_link'),
    '/lvnav/odometer/pulses': ('sensor_msgs/msg/JointState', 'base_link'),
    '/lvnav/gps/fix': ('sensor_msgs/msg/NavSatFix', 'gps'),
    '/lvnav/compass/heading': ('sensor_msgs/msg/Imu', 'base_link'),
    '/lvnav/gps/heading': ('sensor_msgs/msg/Imu', 'base_link'),
    '/lvnav/truth/fix': ('sensor_msgs/msg/NavSatFix', 'gps'),
    '/lvnav/truth/odometry': ('nav_msgs/msg/Odometry', 'map'),
    '/lvnav/truth/sensor_errors': ('diagnostic_msgs/msg/DiagnosticArray', ''),
}


# ------------------------------------------------------------------ fixed CDR layouts
_PRIM = {'i8': 'i1', 'u8': 'u1', 'u16': '<u2', 'i32': '<i4', 'u32': '<u4', 'f64': '<f8'}
_SIZE = {'i8': 1, 'u8': 1, 'u16': 2, 'i32': 4, 'u32': 4, 'f64': 8}


class Layout:
    """The CDR layout of a message whose strings and sequence lengths are fixed.

    ``fields``: ``(name, kind)`` with kind a primitive (``'f64'``...), ``('f64', n)``
    (fixed array), ``('str', text)`` (a constant string) or ``('seq_f64', n)`` (a
    sequence of exactly ``n`` doubles; its length is written as a constant).
    """

    def __init__(self, fields: Iterable[tuple[str, object]]) -> None:
        names, formats, offsets, self.constants = [], [], [], {}
        pos = 0  # relative to the payload start (after the 4-byte header)
        names.append('_encap')
        formats.append('V4')
        offsets.append(0)

        def align(p: int, n: int) -> int:
            return (p + n - 1) // n * n

        def _add(name: str, fmt: object, at: int) -> None:
            names.append(name)
            formats.append(fmt)
            offsets.append(at + 4)

        for name, kind in fields:
            if isinstance(kind, str):
                pos = align(pos, _SIZE[kind])
                _add(name, _PRIM[kind], pos)
                pos += _SIZE[kind]
            elif kind[0] == 'f64':
                pos = align(pos, 8)
                _add(name, ('<f8', (kind[1],)), pos)
                pos += 8 * kind[1]
            elif kind[0] == 'str':
                raw = kind[1].encode() + b'\x00'
                pos = align(pos, 4)
                _add(name + '._len', '<u4', pos)
                self.constants[name + '._len'] = len(raw)
                pos += 4
                if len(raw):
                    _add(name, f'S{len(raw)}', pos)
                    self.constants[name] = raw
                    pos += len(raw)
            elif kind[0] == 'seq_f64':
                pos = align(pos, 4)
                _add(name + '._len', '<u4', pos)
                self.constants[name + '._len'] = kind[1]
                pos += 4
                if kind[1]:
                    pos = align(pos, 8)
                    _add(name, ('<f8', (kind[1],)), pos)
                    pos += 8 * kind[1]
            else:  # pragma: no cover - programming error
                raise ValueError(f'unknown layout kind {kind!r}')
        self.size = pos + 4
        self.dtype = np.dtype({'names': names, 'formats': formats, 'offsets': offsets,
                               'itemsize': self.size})

    def encode(self, n: int, values: dict[str, object]) -> list[bytes]:
        """``n`` messages: ``values`` maps field names to scalars or length-``n`` columns."""
        arr = np.zeros(n, dtype=self.dtype)
        arr['_encap'] = np.void(b'\x00\x01\x00\x00')
        for name, value in {**self.constants, **values}.items():
            arr[name] = value
        buf = arr.tobytes()
        s = self.size
        return [buf[i * s:(i + 1) * s] for i in range(n)]


def _header(frame: str) -> list[tuple[str, object]]:
    return [('sec', 'i32'), ('nanosec', 'u32'), ('frame_id', ('str', frame))]


def _imu(frame: str) -> Layout:
    return Layout([*_header(frame),
        ('orientation', ('f64', 4)), ('orientation_covariance', ('f64', 9)),
        ('angular_velocity', ('f64', 3)), ('angular_velocity_covariance', ('f64', 9)),
        ('linear_acceleration', ('f64', 3)), ('linear_acceleration_covariance', ('f64', 9))])


def _navsat(frame: str) -> Layout:
    return Layout([*_header(frame),
        ('status', 'i8'), ('service', 'u16'), ('latitude', 'f64'), ('longitude', 'f64'),
        ('altitude', 'f64'), ('position_covariance', ('f64', 9)),
        ('position_covariance_type', 'u8')])


VECTOR3_STAMPED = Layout([*_header('base_link'), ('vector', ('f64', 3))])
IMU_BASE = _imu('base_link')
NAVSAT_GPS = _navsat('gps')
JOINT_STATE = Layout([*_header('base_link'),
    ('name._count', 'u32'), ('name0', ('str', 'odometer')), ('position', ('seq_f64', 1)),
    ('velocity', ('seq_f64', 0)), ('effort', ('seq_f64', 0))])
ODOMETRY = Layout([*_header('map'),
    ('child_frame_id', ('str', 'base_link')), ('pose', ('f64', 7)),
    ('pose_covariance', ('f64', 36)), ('twist', ('f64', 6)), ('twist_covariance', ('f64', 36))])
CLOCK = Layout([('sec', 'i32'), ('nanosec', 'u32')])


@dataclass(frozen=True)
class EncodedStream:
    """Serialized messages of one topic: stamps (int ns) and CDR bytes, time order."""

    topic: str
    msgtype: str
    t_ns: np.ndarray
    data: list[bytes]


def _stamps(t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    t_ns = np.round(np.asarray(t) * 1e9).astype(np.int64)
    return t_ns, (t_ns // 1_000_000_000).astype(np.int32), (t_ns % 1_000_000_000).astype(np.uint32)


def _quat_cols(yaw: np.ndarray) -> np.ndarray:
    q = np.zeros((len(yaw), 4))
    q[:, 2] = np.sin(0.5 * yaw)
    q[:, 3] = np.cos(0.5 * yaw)
    return q


def _diag3(a, b, c, n: int) -> np.ndarray:
    cov = np.zeros((n, 9))
    cov[:, 0], cov[:, 4], cov[:, 8] = a, b, c
    return cov


def _first_minus_one(n: int) -> np.ndarray:
    cov = np.zeros((n, 9))
    cov[:, 0] = -1.0
    return cov


def encode_gyro(stream, sim) -> list[EncodedStream]:
    """``/lvnav/gyro/volts`` (Vector3Stamped, z = volts) and ``/lvnav/gyro/imu``."""
    t_ns, sec, nsec = _stamps(stream.t)
    n = len(t_ns)
    vec = np.zeros((n, 3))
    vec[:, 2] = stream.volts
    volts = VECTOR3_STAMPED.encode(n, {'sec': sec, 'nanosec': nsec, 'vector': vec})
    g = sim.gyro
    scale = (g.k_nominal / g.k_true) ** 2
    var = scale * (g.constant.variance + float(g.drift.stationary_covariance()[0, 0])
                   + g.noise.variance_at(g.period_s))
    av = np.zeros((n, 3))
    av[:, 2] = -stream.measured_rate  # CCW positive (REP-103)
    quat = np.zeros((n, 4))
    quat[:, 3] = 1.0
    imu = IMU_BASE.encode(n, {
        'sec': sec, 'nanosec': nsec, 'orientation': quat,
        'orientation_covariance': _first_minus_one(n), 'angular_velocity': av,
        'angular_velocity_covariance': _diag3(UNMEASURED, UNMEASURED, var, n),
        'linear_acceleration_covariance': _first_minus_one(n)})
    return [EncodedStream('/lvnav/gyro/volts', TOPICS['/lvnav/gyro/volts'][0], t_ns, volts),
            EncodedStream('/lvnav/gyro/imu', TOPICS['/lvnav/gyro/imu'][0], t_ns, imu)]


def encode_odometer(stream, sim) -> list[EncodedStream]:
    """``/lvnav/odometer/pulses``: JointState ``position = [count mod 2**32]``."""
    t_ns, sec, nsec = _stamps(stream.t)
    n = len(t_ns)
    count = (np.asarray(stream.count) % PULSE_WRAP).astype(float)
    data = JOINT_STATE.encode(n, {'sec': sec, 'nanosec': nsec, 'name._count': 1,
                                  'position': count[:, None]})
    return [EncodedStream('/lvnav/odometer/pulses', TOPICS['/lvnav/odometer/pulses'][0],
                          t_ns, data)]


def _navsat_values(t, east, north, sim, var_h: float,
                   status: int) -> tuple[np.ndarray, dict]:
    from lvnav_sim.frames import geodetic_from_enu

    t_ns, sec, nsec = _stamps(t)
    lat, lon, alt = geodetic_from_enu(east, north, np.zeros_like(east), *sim.datum)
    n = len(t_ns)
    return t_ns, {'sec': sec, 'nanosec': nsec, 'status': status, 'service': NAVSAT_SERVICE_GPS,
                  'latitude': lat, 'longitude': lon, 'altitude': alt,
                  'position_covariance': _diag3(var_h, var_h, UNMEASURED if var_h else 0.0, n),
                  'position_covariance_type': COVARIANCE_TYPE_DIAGONAL_KNOWN}


def encode_gps(stream, sim) -> list[EncodedStream]:
    """``/lvnav/gps/fix``: only the available fixes (nothing during an outage)."""
    ok = np.asarray(stream.available, dtype=bool)
    status = NAVSAT_STATUS_SBAS_FIX if sim.gps.mode == 'dgps' else NAVSAT_STATUS_FIX
    t_ns, vals = _navsat_values(stream.t[ok], stream.east[ok], stream.north[ok], sim,
                                sim.gps.error_variance_m2, status)
    return [EncodedStream('/lvnav/gps/fix', TOPICS['/lvnav/gps/fix'][0], t_ns,
                          NAVSAT_GPS.encode(len(t_ns), vals))]


def _encode_heading(topic: str, stream, variance) -> EncodedStream:
    ok = np.asarray(stream.available, dtype=bool)
    t_ns, sec, nsec = _stamps(stream.t[ok])
    n = len(t_ns)
    var = np.broadcast_to(np.asarray(variance, dtype=float), ok.shape)[ok]
    data = IMU_BASE.encode(n, {
        'sec': sec, 'nanosec': nsec, 'orientation': _quat_cols(heading_to_yaw(stream.heading[ok])),
        'orientation_covariance': _diag3(UNMEASURED, UNMEASURED, var, n),
        'angular_velocity_covariance': _first_minus_one(n),
        'linear_acceleration_covariance': _first_minus_one(n)})
    return EncodedStream(topic, TOPICS[topic][0], t_ns, data)


def encode_truth(stream, sim) -> list[EncodedStream]:
    """``/lvnav/truth/fix`` (exact, zero covariance) and ``/lvnav/truth/odometry``."""
    t_ns, vals = _navsat_values(stream.t, stream.x, stream.y, sim, 0.0, NAVSAT_STATUS_FIX)
    n = len(t_ns)
    fix = NAVSAT_GPS.encode(n, vals)
    pose = np.zeros((n, 7))
    pose[:, 0], pose[:, 1] = stream.x, stream.y
    pose[:, 3:] = _quat_cols(heading_to_yaw(stream.heading))
    twist = np.zeros((n, 6))
    twist[:, 0] = stream.speed  # base_link x forward
    twist[:, 5] = -stream.yaw_rate  # CCW positive
    odom = ODOMETRY.encode(n, {'sec': vals['sec'], 'nanosec': vals['nanosec'], 'pose': pose,
                               'twist': twist})
    return [EncodedStream('/lvnav/truth/fix', TOPICS['/lvnav/truth/fix'][0], t_ns, fix),
            EncodedStream('/lvnav/truth/odometry', TOPICS['/lvnav/truth/odometry'][0], t_ns,
                          odom)]


def _cdr_str(buf: bytearray, raw: bytes) -> None:
    """Append a CDR string (``raw`` includes its NUL) aligned to 4 after the header."""
    buf += b'\x00' * (-(len(buf) - 4) % 4)
    buf += struct.pack('<I', len(raw))
    buf += raw


def diagnostic_array_cdr(sec: int, nanosec: int, name: str, message: str, hardware_id: str,
                         values: list[tuple[str, str]], level: int = 0) -> bytes:
    """One ``diagnostic_msgs/DiagnosticArray`` with a single status, as CDR bytes."""
    buf = bytearray(b'\x00\x01\x00\x00')
    buf += struct.pack('<iI', sec, nanosec)
    _cdr_str(buf, b'\x00')  # frame_id ''
    buf += b'\x00' * (-(len(buf) - 4) % 4)
    buf += struct.pack('<IB', 1, level)
    for text in (name, message, hardware_id):
        _cdr_str(buf, text.encode() + b'\x00')
    buf += b'\x00' * (-(len(buf) - 4) % 4)
    buf += struct.pack('<I', len(values))
    for key, value in values:
        _cdr_str(buf, key.encode() + b'\x00')
        _cdr_str(buf, value.encode() + b'\x00')
    return bytes(buf)


def encode_errors(stream, sim=None) -> list[EncodedStream]:
    """``/lvnav/truth/sensor_errors``: one DiagnosticStatus ``sim_node: true sensor errors``
    whose key/values are the error values (keys carry their units)."""
    t_ns, sec, nsec = _stamps(stream.t)
    keys = sorted(stream.values)
    cols = [np.asarray(stream.values[k], dtype=float).tolist() for k in keys]
    out = [diagnostic_array_cdr(int(sec[i]), int(nsec[i]), 'sim_node: true sensor errors',
                                'reference values', 'lvnav_sim',
                                [(k, repr(c[i])) for k, c in zip(keys, cols, strict=True)])
           for i in range(len(t_ns))]
    return [EncodedStream('/lvnav/truth/sensor_errors',
                          TOPICS['/lvnav/truth/sensor_errors'][0], t_ns, out)]


def encode_chunk(chunk, sim) -> list[EncodedStream]:
    """Every topic of one :class:`lvnav_sim.simulation.SimChunk` (``sim``: its Simulator)."""
    out: list[EncodedStream] = []
    if chunk.gyro is not None:
        out += encode_gyro(chunk.gyro, sim)
    if chunk.odometer is not None:
        out += encode_odometer(chunk.odometer, sim)
    if chunk.gps is not None:
        out += encode_gps(chunk.gps, sim)
    if chunk.compass is not None:
        out.append(_encode_heading('/lvnav/compass/heading', chunk.compass,
                                   sim.compass.error_variance_rad2(chunk.compass.heading)))
    if chunk.gps_heading is not None:
        out.append(_encode_heading('/lvnav/gps/heading', chunk.gps_heading,
                                   sim.gps_heading.error_variance_rad2))
    out += encode_truth(chunk.truth, sim)
    out += encode_errors(chunk.errors, sim)
    return out


def encode_clock(t_ns: np.ndarray) -> list[bytes]:
    """``rosgraph_msgs/Clock`` messages for the sim times ``t_ns``."""
    t_ns = np.asarray(t_ns, dtype=np.int64)
    return CLOCK.encode(len(t_ns), {'sec': (t_ns // 1_000_000_000).astype(np.int32),
                                    'nanosec': (t_ns % 1_000_000_000).astype(np.uint32)})


def merge_time_order(streams: list[EncodedStream]) -> list[tuple[int, str, bytes]]:
    """All messages of ``streams`` as ``(t_ns, topic, data)`` in time order (stable: at
    equal stamps, the order of ``streams``)."""
    if not streams:
        return []
    t = np.concatenate([s.t_ns for s in streams])
    which = np.concatenate([np.full(len(s.t_ns), i) for i, s in enumerate(streams)])
    idx = np.concatenate([np.arange(len(s.t_ns)) for s in streams])
    order = np.lexsort((which, t))
    topics = [s.topic for s in streams]
    datas = [s.data for s in streams]
    return [(tt, topics[w], datas[w][i]) for tt, w, i in
            zip(t[order].tolist(), which[order].tolist(), idx[order].tolist(), strict=True)]


#: what :func:`covariance_problem` found, by reason (the rejection counters' keys)
COVARIANCE_PROBLEMS = {
    'covariance_not_finite': 'has non-finite entries',
    'covariance_asymmetric': 'is not symmetric',
    'covariance_negative_variance': 'has a negative variance',
}


def covariance_problem(cov) -> str | None:
    """Why a message's covariance (a square matrix) is unusable, or ``None``: one of the
    keys of :data:`COVARIANCE_PROBLEMS` (tested in that order; symmetry to 1e-9 relative,
    1e-12 absolute, so a filter's rounding passes)."""
    a = np.asarray(cov, dtype=float)
    n = len(a)
    if a.shape != (n, n):
        raise ValueError(f'covariance_problem: a square matrix, not shape {a.shape}')
    return flat_covariance_problem(a.ravel().tolist(), n)


def flat_covariance_problem(values: list[float], n: int) -> str | None:
    """:func:`covariance_problem` of an ``n`` x ``n`` matrix given row by row as ``n * n``
    plain floats (a message's covariance field as it comes: ``ekf_node`` checks one per
    message; plain floats take ~3 us, numpy's allclose took ~150 us)."""
    if not all(map(math.isfinite, values)):
        return 'covariance_not_finite'
    for ij, ji in _mirrored(n):      # np.allclose(cov, cov.T): |a - b| <= atol + rtol |b|,
        a, b = values[ij], values[ji]    # at (i, j) and at (j, i): to rtol the smaller |.|
        if not abs(a - b) <= 1e-12 + 1e-9 * min(abs(a), abs(b)):
            return 'covariance_asymmetric'
    if n and min(values[::n + 1]) < 0.0:     # the diagonal
        return 'covariance_negative_variance'
    return None


@lru_cache(maxsize=8)
def _mirrored(n: int) -> tuple[tuple[int, int], ...]:
    """The flat indices ``(i n + j, j n + i)`` of an ``n`` x ``n`` matrix's entries above
    the diagonal and of their mirrors below it."""
    return tuple((i * n + j, j * n + i) for i in range(n - 1) for j in range(i + 1, n))
