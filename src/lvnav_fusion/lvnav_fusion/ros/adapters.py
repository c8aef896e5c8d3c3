"""Messages <-> plain records for the fusion (no rclpy): one mapping for node and bags.

Both ``ekf_node`` (raw subscriptions, deserialized here) and ``lvnav fuse`` (bags) hand
rosbags message objects (``lvnav_sim.bagio`` typestore) to :func:`to_measurement`, and
publish / write the CDR bytes of the messages built by :func:`odometry_message`,
:func:`sensor_errors_message` and :func:`diagnostics_message`.

Inputs: :func:`input_topics` and :func:`to_measurement` are
:mod:`lvnav_fusion.ros.inputs`' (re-exported here): each sensor module declares its
inputs (message type, the part read, topic and covariance keys), one generic path reads
them.

Outputs: ``/lvnav/fusion/odometry`` (``nav_msgs/Odometry``, ``map`` -> ``base_link``,
pose covariance from ``px, py, theta`` (yaw variance = heading variance), twist
``linear.x = V``, ``angular.z = -(omega_meas - gyro_bias)``);
``/lvnav/fusion/sensor_errors`` (``diagnostic_msgs/DiagnosticArray``, one status
``ekf_node: sensor errors`` whose key/values are the estimated error states with their
1-sigma, units in the key names: ``gyro_bias_rad_s``, ``gyro_bias_sigma_rad_s``,
``odometer_scale_factor_bias_m_per_pulse``, ``compass_bias_rad``,
``gps_heading_bias_rad``, ``gps_bias_east_m``, ``gps_bias_north_m``);
``/diagnostics``: per-input accepted/rejected counts (by reason) and last test ratio,
filter health (``initialized``, ``resets``, ``max_sigma_position_m``).
"""

from __future__ import annotations

import math
import struct
from collections.abc import Iterable, Mapping
from functools import lru_cache
from typing import Any

import numpy as np

from lvnav_fusion.estimator.records import Estimate
from lvnav_fusion.estimator.state import State
from lvnav_fusion.ros import odometry_values
from lvnav_fusion.ros.cdr import Status, diagnostic_array_cdr
from lvnav_fusion.ros.cdr_read import (
    _store,
    _vector3_stamped,  # noqa: F401 (the tests' name)
    decode,
)
from lvnav_fusion.ros.inputs import MAP_FRAME, input_topics, stamp_ns, to_measurement
from lvnav_fusion.ros.odometry_values import (
    FIELDS,
    NOT_ESTIMATED,
    all_finite,
    odometry_fields,
)
from lvnav_sim.frames import quaternion_from_heading

__all__ = [
    'ODOMETRY_TOPIC',
    'SENSOR_ERRORS_TOPIC',
    'diagnostics_cdr',
    'diagnostics_message',
    'finite_estimate',
    'input_topics',
    'odometry_cdr',
    'odometry_message',
    'sensor_errors_cdr',
    'sensor_errors_message',
    'serialize',
    'stamp_ns',
    'to_measurement',
    'warm_up',
]

ODOMETRY_TOPIC = '/lvnav/fusion/odometry'
SENSOR_ERRORS_TOPIC = '/lvnav/fusion/sensor_errors'
DIAGNOSTICS_TOPIC = '/diagnostics'


def _types():
    return _store().types


def serialize(msg: Any) -> bytes:
    """CDR bytes of a rosbags message (what the node publishes and bags store)."""
    return bytes(_store().serialize_cdr(msg, msg.__msgtype__))


def deserialize(data: bytes, msgtype: str) -> Any:
    """A rosbags message object from CDR bytes (the node's common inputs by the direct
    decoders of :mod:`lvnav_fusion.ros.cdr_read` when they can: the same objects)."""
    msg = decode(data, msgtype)
    if msg is not None:
        return msg
    return _store().deserialize_cdr(bytes(data), msgtype)


def warm_up(msgtypes: Iterable[str]) -> None:
    """Build the type store and the CDR code of ``msgtypes`` and of the outputs, and load
    the odometry's kernels, now (about 0.2 s), not inside the first message's callback."""
    store = _store()
    for msgtype in (*msgtypes, 'nav_msgs/msg/Odometry', 'diagnostic_msgs/msg/DiagnosticArray'):
        store.get_msgdef(msgtype)
    odometry_values.warm()             # the odometry's compiled kernels (disk cache)


# --- outputs ---------------------------------------------------------------------------------
def _header(t_ns: int, frame: str) -> Any:
    T = _types()
    return T['std_msgs/msg/Header'](
        stamp=T['builtin_interfaces/msg/Time'](sec=t_ns // 1_000_000_000,
                                               nanosec=t_ns % 1_000_000_000),
        frame_id=frame)


def odometry_message(est: Estimate, t_ns: int | None = None, frame_id: str = MAP_FRAME,
                     child_frame_id: str = 'base_link') -> Any:
    """``nav_msgs/Odometry`` of an estimate (REP-103: yaw = pi/2 - theta)."""
    T = _types()
    t_ns = round(est.stamp * 1e9) if t_ns is None else t_ns
    pose_cov, twist_cov, (qx, qy, qz, qw), rate = _odometry_values(est)
    Vec, Quat, Pt = (T['geometry_msgs/msg/Vector3'], T['geometry_msgs/msg/Quaternion'],
                     T['geometry_msgs/msg/Point'])
    return T['nav_msgs/msg/Odometry'](
        header=_header(t_ns, frame_id), child_frame_id=child_frame_id,
        pose=T['geometry_msgs/msg/PoseWithCovariance'](
            pose=T['geometry_msgs/msg/Pose'](
                position=Pt(x=est.get('px'), y=est.get('py'), z=0.0),
                orientation=Quat(x=qx, y=qy, z=qz, w=qw)),
            covariance=pose_cov.reshape(36)),
        twist=T['geometry_msgs/msg/TwistWithCovariance'](
            twist=T['geometry_msgs/msg/Twist'](linear=Vec(x=est.get('V'), y=0.0, z=0.0),
                                               angular=Vec(x=0.0, y=0.0, z=-rate)),
            covariance=twist_cov.reshape(36)))


def _odometry_values(est: Estimate) -> tuple[np.ndarray, np.ndarray, tuple, float]:
    names = est.names
    ix, iy, iv, ith, ib = (names.index(n) for n in ('px', 'py', 'V', 'theta', 'gyro_bias'))
    P = est.P
    pose_cov = np.zeros((6, 6))
    pose_cov[0, 0], pose_cov[0, 1] = P[ix, ix], P[ix, iy]
    pose_cov[1, 0], pose_cov[1, 1] = P[iy, ix], P[iy, iy]
    pose_cov[0, 5] = pose_cov[5, 0] = -P[ix, ith]     # d yaw = -d theta
    pose_cov[1, 5] = pose_cov[5, 1] = -P[iy, ith]
    pose_cov[5, 5] = P[ith, ith]
    pose_cov[2, 2] = pose_cov[3, 3] = pose_cov[4, 4] = NOT_ESTIMATED
    twist_cov = np.zeros((6, 6))
    twist_cov[0, 0] = P[iv, iv]
    twist_cov[5, 5] = P[ib, ib]
    for i in (1, 2, 3, 4):
        twist_cov[i, i] = NOT_ESTIMATED
    quat = quaternion_from_heading(float(est.x[ith]))
    rate = est.omega - float(est.x[ib])
    return pose_cov, twist_cov, quat, rate


@lru_cache(maxsize=8)
def _odom_head(frame_id: str, child_frame_id: str) -> bytes:
    """CDR layout of nav_msgs/Odometry (XCDR1, little endian) up to its 85 float64
    (position, orientation, pose covariance, linear, angular, twist covariance):
    encapsulation, stamp, the two frame strings, padding to 8 (36 bytes for 'map' and
    'base_link'). The test compares it with rosbags' serializer byte for byte."""
    head = b'\x00\x01\x00\x00' + b'\x00' * 8
    for name in (frame_id, child_frame_id):
        data = name.encode() + b'\x00'
        head += b'\x00' * (-(len(head) - 4) % 4) + len(data).to_bytes(4, 'little') + data
    return head + b'\x00' * (-(len(head) - 4) % 8)


_STAMP = struct.Struct('<iI')


@lru_cache(maxsize=8)
def _odometry_indices(names: tuple[str, ...]) -> tuple[int, ...]:
    return tuple(names.index(n) for n in ('px', 'py', 'V', 'theta', 'gyro_bias'))


def finite_estimate(est: Estimate) -> bool:
    """No NaN or inf in the estimate's state or covariance (what ``ekf_node`` and ``lvnav
    fuse`` check before publishing or writing more than the odometry: a filter that is
    not finite is reset; compiled, :func:`~lvnav_fusion.ros.odometry_values.all_finite`)."""
    return all_finite(est.x, est.P)


def odometry_cdr(est: Estimate, t_ns: int | None = None, frame_id: str = MAP_FRAME,
                 child_frame_id: str = 'base_link') -> bytes | None:
    """CDR bytes of :func:`odometry_message` (what the node publishes), encoded directly:
    the cached head of the frames, the stamp, and the 85 float64 the message carries
    (:func:`_odometry_values`' numbers, computed by one compiled call,
    :func:`~lvnav_fusion.ros.odometry_values.odometry_fields`); None when a value it
    carries is not finite (NaN, inf: the node then resets the filter instead of
    publishing it)."""
    t_ns = round(est.stamp * 1e9) if t_ns is None else t_ns
    fields = np.empty(FIELDS)
    if not odometry_fields(est.x, est.P, est.omega, *_odometry_indices(est.names), fields):
        return None
    head = bytearray(_odom_head(frame_id, child_frame_id))
    _STAMP.pack_into(head, 4, *divmod(int(t_ns), 1_000_000_000))
    return bytes(head) + fields.tobytes()


_ERROR_KEYS = {
    'gyro_bias': ('gyro_bias_rad_s', 'gyro_bias_sigma_rad_s'),
    'odo_sf_bias': ('odometer_scale_factor_bias_m_per_pulse',
                    'odometer_scale_factor_bias_sigma_m_per_pulse'),
    'compass_bias': ('compass_bias_rad', 'compass_bias_sigma_rad'),
    'gps_heading_bias': ('gps_heading_bias_rad', 'gps_heading_bias_sigma_rad'),
}


def sensor_error_values(est: Estimate) -> dict[str, float]:
    """Estimated sensor errors and their 1-sigma, by key (units in the key names)."""
    out: dict[str, float] = {}
    for state, (key, sigma_key) in _ERROR_KEYS.items():
        if state in est.names:
            out[key] = est.get(state)
            out[sigma_key] = est.std(state)
    if 'gps_lambda_x' in est.names:
        i = {n: k for k, n in enumerate(est.names)}
        dgps = est.gps_mode == 'dgps'
        x, P = est.x, est.P
        for axis, name in (('x', 'east'), ('y', 'north')):
            rows = [i[f'gps_lambda_{axis}']] + ([i[f'gps_xi_{axis}']] if dgps else [])
            out[f'gps_bias_{name}_m'] = float(sum(x.item(r) for r in rows))
            out[f'gps_bias_{name}_sigma_m'] = math.sqrt(max(
                sum(P.item(a, b) for a in rows for b in rows), 0.0))
    return out


def _status(name: str, level: int, message: str, values: Mapping[str, Any]) -> Status:
    return (level, name, message, 'lvnav', [(str(k), _fmt(v)) for k, v in values.items()])


def _array_message(t_ns: int, statuses: list[Status]) -> Any:
    """The rosbags ``DiagnosticArray`` of plain statuses (what bags store)."""
    T = _types()
    KV, DS = T['diagnostic_msgs/msg/KeyValue'], T['diagnostic_msgs/msg/DiagnosticStatus']
    return T['diagnostic_msgs/msg/DiagnosticArray'](header=_header(t_ns, ''), status=[
        DS(level=level, name=name, message=message, hardware_id=hw,
           values=[KV(key=k, value=v) for k, v in values])
        for level, name, message, hw, values in statuses])


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f'{v:.9g}'
    return str(v)


def sensor_errors_message(est: Estimate, t_ns: int | None = None) -> Any:
    """``/lvnav/fusion/sensor_errors``: the estimated error states (module docstring)."""
    t_ns = round(est.stamp * 1e9) if t_ns is None else t_ns
    return _array_message(t_ns, _sensor_errors_statuses(est))


def sensor_errors_cdr(est: Estimate, t_ns: int) -> bytes:
    """CDR bytes of :func:`sensor_errors_message` (what the node publishes), encoded
    directly (~10 us; ~60 through rosbags)."""
    return diagnostic_array_cdr(t_ns, '', _sensor_errors_statuses(est))


def _sensor_errors_statuses(est: Estimate) -> list[Status]:
    return [_status('ekf_node: sensor errors', 0, 'estimated', sensor_error_values(est))]


def diagnostics_message(summary: Mapping[str, Any], t_ns: int, initialized: bool,
                        est: Estimate | None, extra: Mapping[str, Any] | None = None) -> Any:
    """``/diagnostics``: one status per input kind (counts, last test ratio) and one for
    the filter's health."""
    return _array_message(t_ns, diagnostics_statuses(summary, initialized, est, extra))


def diagnostics_cdr(summary: Mapping[str, Any], t_ns: int, initialized: bool,
                    est: Estimate | None, extra: Mapping[str, Any] | None = None) -> bytes:
    """CDR bytes of :func:`diagnostics_message`, encoded directly."""
    return diagnostic_array_cdr(t_ns, '', diagnostics_statuses(summary, initialized, est, extra))


def diagnostics_statuses(summary: Mapping[str, Any], initialized: bool, est: Estimate | None,
                         extra: Mapping[str, Any] | None = None) -> list[Status]:
    """The statuses of :func:`diagnostics_message`."""
    statuses = []
    for kind, counts in sorted(summary.items()):
        if not isinstance(counts, Mapping):
            continue
        level = 1 if counts.get('rejected', 0) > counts.get('accepted', 0) else 0
        statuses.append(_status(f'ekf_node: input {kind}', level,
                                f"{counts.get('accepted', 0)} accepted, "
                                f"{counts.get('rejected', 0)} rejected", counts))
    health: dict[str, Any] = {'initialized': initialized, 'resets': summary.get('resets', 0)}
    level = 0 if initialized else 1
    if est is not None:
        ok = bool(np.all(np.isfinite(est.x)) and np.all(np.isfinite(est.P)))
        health['state_finite'] = ok
        var_m2 = est.P[State.PX, State.PX] + est.P[State.PY, State.PY]
        health['sigma_position_m'] = float(math.sqrt(max(var_m2, 0.0)))
        level = 0 if ok else 2
    health.update(extra or {})
    statuses.append(_status('ekf_node: filter', level,
                            'running' if initialized else
                            f"waiting for {health.get('waiting_for', 'a fix and a heading')}",
                            health))
    return statuses
