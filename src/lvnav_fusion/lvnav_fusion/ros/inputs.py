"""Input messages -> fusion records (no rclpy), driven by the sensor definitions.

Each sensor module declares its ROS inputs (:class:`lvnav_fusion.sensors.base.Input`:
name, record kind, message type, the *reader* of the message part, the configuration
keys of its topic, covariance source and field); this module holds one reader per
message part and one generic path, :func:`to_measurement`. ``ekf_node`` (raw
subscriptions, deserialized by ``ros/adapters.py``) and ``lvnav fuse`` (bags) hand it
rosbags message objects (``lvnav_sim.bagio`` typestore).

Readers (each returns the value and the covariance to use, or None for the filter's):

- ``vector3_z``: ``geometry_msgs/Vector3Stamped`` ``vector.z`` (the gyro volts);
- ``imu_angular_velocity``: ``sensor_msgs/Imu`` ``angular_velocity`` rotated into
  ``base_link`` by the input's mount (``fusion.<input>.mount_*_deg``,
  :mod:`lvnav_fusion.ros.mounting`), about the axis the input's ``field_key`` names
  (CCW+, REP-103), its variance that axis's of the covariance rotated alike;
  ``angular_velocity_covariance[0] == -1`` (absent) is ``invalid``;
- ``joint_position``: ``sensor_msgs/JointState`` ``position`` of the joint the input's
  ``field`` names: a cumulative count modulo 2**32;
- ``odometry_twist``: ``nav_msgs/Odometry`` ``twist.twist.linear.x`` and its variance;
- ``odometry_twist_yaw_rate``: ``nav_msgs/Odometry`` ``twist.twist.angular.z`` (a wheel
  odometry's yaw rate, CCW+) and its variance (``[5][5]``);
- ``navsat_fix``: ``sensor_msgs/NavSatFix``: ``status.status < 0`` (NO_FIX, UNKNOWN) is
  ``no_fix``, latitude/longitude must be finite and in range, a declared covariance
  finite, symmetric, positive on the diagonal (and its horizontal block positive
  definite when used); positions become ENU at the datum (``datum.*``, exact WGS-84);
- ``odometry_orientation``: ``nav_msgs/Odometry`` ``pose.pose.orientation``: thesis
  heading ``pi/2 - yaw``, variance the pose covariance's yaw entry;
- ``imu_orientation``: ``sensor_msgs/Imu`` orientation (``orientation_covariance[0] ==
  -1``: none) of ``base_link`` (the sensor's times the inverse of its mount): thesis
  heading ``pi/2 - yaw``, variance the yaw entry (in ``base_link`` axes);
- ``pose_position``: ``geometry_msgs/PoseWithCovarianceStamped`` in frame ``map`` (any
  other ``frame_id``: ``wrong_frame``): x, y and the 2x2 position block of its covariance
  (symmetric positive definite).

A message's covariance is used when the input's ``covariance_key`` is ``message`` (and
the variance is positive). Covariances must be finite, symmetric and without negative
variances (``bad_covariance``). The physical limits of the values (gyro full scale,
vehicle speed and yaw rate) are checked by the core (``FusionCore.screen``). Every
refusal raises :class:`lvnav_fusion.errors.InputRejectedError` with a reason.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from lvnav_fusion import sensors
from lvnav_fusion.errors import InputRejectedError
from lvnav_fusion.estimator.records import Measurement
from lvnav_fusion.ros.mounting import Mount
from lvnav_fusion.ros.mounting import input_prefix as _prefix
from lvnav_fusion.sensors.base import Input
from lvnav_sim.frames import enu_from_geodetic, heading_from_quaternion
from lvnav_sim.ros.adapters import COVARIANCE_PROBLEMS, flat_covariance_problem

__all__ = ['MAP_FRAME', 'READERS', 'input_topics', 'stamp_ns', 'to_measurement',
           'topic_inputs']

MAP_FRAME = 'map'           # the frame of the filter's position (ENU at the datum)
Datum = tuple[float, float, float]
Reading = tuple[Any, Any]   # (value, covariance or None)


def input_topics(cfg: Mapping[str, Any]) -> dict[str, tuple[str, str]]:
    """``topic -> (message type, input name)`` of the inputs the configuration selects
    (the enabled sensors' inputs whose ``selected(cfg)`` holds, registry order)."""
    out: dict[str, tuple[str, str]] = {}
    for sensor in sensors.enabled(cfg):
        for spec in sensor.inputs:
            if spec.selected(cfg):
                out[cfg[spec.topic_key]] = (spec.msgtype, spec.name)
    return out


def topic_inputs(cfg: Mapping[str, Any]) -> dict[str, tuple[str, tuple[str, ...]]]:
    """``topic -> (message type, input names)``: every input the configuration selects,
    grouped by topic, so one topic feeds any number of inputs (an ``Imu``: angular
    velocity -> ``gyro_imu``, orientation -> ``compass``), as robot_localization's
    ``imu0`` feeds its rates and orientation. (:func:`input_topics` keeps one input per
    topic.) Two inputs of different message types on one topic are a
    :class:`~lvnav_sim.config.ConfigError` naming both keys."""
    from lvnav_sim.config import ConfigError

    out: dict[str, tuple[str, tuple[str, ...]]] = {}
    keys: dict[str, str] = {}
    for sensor in sensors.enabled(cfg):
        for spec in sensor.inputs:
            if not spec.selected(cfg):
                continue
            topic = cfg[spec.topic_key]
            if topic in out:
                msgtype, names = out[topic]
                if msgtype != spec.msgtype:
                    raise ConfigError(f'{spec.topic_key}: topic {topic!r} is also '
                                      f'{keys[topic]} ({msgtype}), not {spec.msgtype}')
                out[topic] = (msgtype, (*names, spec.name))
            else:
                out[topic] = (spec.msgtype, (spec.name,))
                keys[topic] = spec.topic_key
    return out


def stamp_ns(header: Any) -> int:
    """Header stamp in integer nanoseconds."""
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def to_measurement(name: str, msg: Any, cfg: Mapping[str, Any],
                   datum: Datum | None = None) -> Measurement:
    """One input message -> a :class:`Measurement` (or :class:`InputRejectedError`).

    ``name`` is the second element of :func:`input_topics` (an input of a sensor
    module); ``datum`` (lat, lon, h) overrides the configured ``datum.*`` (``lvnav fuse``
    with ``fusion.datum: first_fix``).
    """
    spec = sensors.INPUTS.get(name)
    if spec is None:
        raise InputRejectedError('invalid', f'unknown input kind {name!r}')
    t = stamp_ns(msg.header) * 1e-9
    value, cov = READERS[spec.reader](spec, msg, cfg, datum)
    if spec.convert is not None:
        value = spec.convert(value, cfg)
    return Measurement.of(spec.kind, t, value, cov)


def _finite(name: str, *values: float) -> None:
    for v in values:
        if not math.isfinite(float(v)):
            raise InputRejectedError('invalid', f'{name}: non-finite value {v!r}')


def _flat(values: Any, n: int) -> list[float]:
    """A message's ``n`` x ``n`` covariance field as ``n * n`` plain floats, row by row
    (one numpy call for the float64 array rosbags gives; anything else through numpy's
    reshape, which raises for another size)."""
    if type(values) is np.ndarray and values.shape == (n * n,):
        return values.tolist()
    return np.asarray(values, dtype=float).reshape(n, n).ravel().tolist()


def _check_cov(what: str, values: list[float], n: int) -> None:
    problem = flat_covariance_problem(values, n)
    if problem:
        raise InputRejectedError('bad_covariance',
                                 f'{what}: covariance {COVARIANCE_PROBLEMS[problem]}')


def _use_message(spec: Input, cfg: Mapping[str, Any], variance: float) -> bool:
    return (spec.covariance_key is not None and cfg[spec.covariance_key] == 'message'
            and variance > 0.0)


def _positive_definite(what: str, cov: Any, which: str = 'position') -> None:
    """``bad_covariance`` unless the symmetric ``cov`` is positive definite."""
    if np.linalg.eigvalsh(cov).min() <= 0.0:
        raise InputRejectedError('bad_covariance',
                                 f'{what}: {which} covariance is not positive definite')


def _unit_quaternion(name: str, q: Any) -> tuple[float, float, float, float]:
    """A message's quaternion ``(x, y, z, w)`` normalised; ``invalid`` when a part is not
    finite or its norm is not near 1."""
    x, y, z, w = q.x, q.y, q.z, q.w
    _finite(name, x, y, z, w)
    norm = math.sqrt(x**2 + y**2 + z**2 + w**2)
    if not 0.5 < norm < 1.5:
        raise InputRejectedError('invalid', f'{name}: quaternion norm {norm:.3g} is not 1')
    return x / norm, y / norm, z / norm, w / norm


def _variance_in_base(mount: Mount, c: list[float], i: int) -> float:
    """Variance ``i`` (axis x, y, z) in ``base_link`` axes of a sensor-frame covariance
    (9 floats): ``(R C R^T)[i, i]``."""
    if mount.identity:
        return c[4 * i]
    R = mount.matrix()
    return float((R @ np.reshape(c, (3, 3)) @ R.T)[i, i])


# --- readers, one per message part ------------------------------------------------------------
def _vector3_z(spec: Input, msg: Any, cfg: Mapping[str, Any], datum: Datum | None) -> Reading:
    value = float(msg.vector.z)
    _finite(spec.name, value)
    return value, None


def _imu_angular_velocity(spec: Input, msg: Any, cfg: Mapping[str, Any],
                          datum: Datum | None) -> Reading:
    c = _flat(msg.angular_velocity_covariance, 3)
    if c[0] == -1.0:
        raise InputRejectedError('invalid', 'imu: angular_velocity marked absent (-1)')
    _check_cov('imu angular velocity', c, 3)
    w = msg.angular_velocity
    mount = Mount.from_config(cfg, _prefix(spec))
    base = mount.rate_in_base(w.x, w.y, w.z)                   # in base_link
    axis = cfg[spec.field_key]
    i = 'xyz'.index(axis[-1])
    rate = float(base[i]) * (-1.0 if axis[0] == '-' else 1.0)
    _finite(spec.name, rate)
    if spec.covariance_key is None or cfg[spec.covariance_key] != 'message':
        return rate, None
    var = _variance_in_base(mount, c, i)
    return rate, [[var]] if _use_message(spec, cfg, var) else None


def _joint_position(spec: Input, msg: Any, cfg: Mapping[str, Any],
                    datum: Datum | None) -> Reading:
    names = list(msg.name)
    joint = spec.field
    if joint not in names or len(msg.position) <= names.index(joint):
        raise InputRejectedError('invalid', f'{spec.name}: no joint named {joint!r}')
    count = float(msg.position[names.index(joint)])
    _finite(spec.name, count)
    if count < 0 or count >= 2**32 or count != math.floor(count):
        raise InputRejectedError('invalid', f'{spec.name}: count {count!r} is not an integer '
                                 'in [0, 2**32)')
    return count, None


def _odometry_twist(spec: Input, msg: Any, cfg: Mapping[str, Any],
                    datum: Datum | None) -> Reading:
    v = float(msg.twist.twist.linear.x)
    _finite(spec.name, v)
    c = _flat(msg.twist.covariance, 6)
    _check_cov('odometry twist', c, 6)
    return v, [[c[0]]] if _use_message(spec, cfg, c[0]) else None


def _odometry_twist_yaw_rate(spec: Input, msg: Any, cfg: Mapping[str, Any],
                             datum: Datum | None) -> Reading:
    """A ``nav_msgs/Odometry``'s yaw rate ``twist.twist.angular.z`` (rad/s, CCW+, about
    its child frame's z, base_link's), variance the twist covariance's ``[5][5]``."""
    rate = float(msg.twist.twist.angular.z)
    _finite(spec.name, rate)
    c = _flat(msg.twist.covariance, 6)
    _check_cov('odometry twist', c, 6)
    return rate, [[c[35]]] if _use_message(spec, cfg, c[35]) else None


def _imu_orientation(spec: Input, msg: Any, cfg: Mapping[str, Any],
                     datum: Datum | None) -> Reading:
    name = spec.name
    c = _flat(msg.orientation_covariance, 3)
    if c[0] == -1.0:
        raise InputRejectedError('invalid', f'{name}: orientation marked absent (-1)')
    q = _unit_quaternion(name, msg.orientation)
    _check_cov(name, c, 3)
    mount = Mount.from_config(cfg, _prefix(spec))
    heading = heading_from_quaternion(*mount.base_orientation(q))
    var = _variance_in_base(mount, c, 2)
    return heading, [[var]] if _use_message(spec, cfg, var) else None


def _odometry_orientation(spec: Input, msg: Any, cfg: Mapping[str, Any],
                          datum: Datum | None) -> Reading:
    """A ``nav_msgs/Odometry`` pose's heading (its child frame's, base_link's), variance
    the yaw entry of the pose covariance."""
    q = _unit_quaternion(spec.name, msg.pose.pose.orientation)
    c = _flat(msg.pose.covariance, 6)
    _check_cov('odometry pose', c, 6)
    heading = heading_from_quaternion(*q)
    return heading, [[c[35]]] if _use_message(spec, cfg, c[35]) else None


def _navsat_fix(spec: Input, msg: Any, cfg: Mapping[str, Any], datum: Datum | None) -> Reading:
    name = spec.name
    status = int(msg.status.status)
    if status < 0:
        raise InputRejectedError('no_fix', f'{name}: status {status} (no fix)')
    lat, lon, alt = float(msg.latitude), float(msg.longitude), float(msg.altitude)
    _finite(name, lat, lon)
    if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
        raise InputRejectedError('invalid', f'{name}: impossible latitude/longitude {lat}, {lon}')
    cov = None
    if int(msg.position_covariance_type) != 0:
        c = _flat(msg.position_covariance, 3)
        _check_cov(name, c, 3)
        if cfg[spec.covariance_key] == 'message':
            cov = np.array(((c[0], c[1]), (c[3], c[4])))
            _positive_definite(name, cov, 'horizontal')
    if datum is None:
        datum = (cfg['datum.latitude_deg'], cfg['datum.longitude_deg'], cfg['datum.altitude_m'])
    if not math.isfinite(alt):
        alt = datum[2]
    east, north, _ = enu_from_geodetic(lat, lon, alt, datum[0], datum[1], datum[2]).tolist()
    return [east, north], cov


def _pose_position(spec: Input, msg: Any, cfg: Mapping[str, Any],
                   datum: Datum | None) -> Reading:
    if msg.header.frame_id != MAP_FRAME:
        raise InputRejectedError('wrong_frame', f'map pose: frame {msg.header.frame_id!r}, '
                                 f'expected {MAP_FRAME!r}')
    p = msg.pose.pose.position
    _finite(spec.name, p.x, p.y)
    c = _flat(msg.pose.covariance, 6)
    _check_cov('map pose', c, 6)
    cov = np.array(((c[0], c[1]), (c[6], c[7])))
    _positive_definite('map pose', cov)
    return [p.x, p.y], cov


#: The reader of each message part (``Input.reader``).
READERS: Mapping[str, Callable[[Input, Any, Mapping[str, Any], Datum | None], Reading]] = {
    'vector3_z': _vector3_z,
    'imu_angular_velocity': _imu_angular_velocity,
    'joint_position': _joint_position,
    'odometry_twist': _odometry_twist,
    'odometry_twist_yaw_rate': _odometry_twist_yaw_rate,
    'imu_orientation': _imu_orientation,
    'odometry_orientation': _odometry_orientation,
    'navsat_fix': _navsat_fix,
    'pose_position': _pose_position,
}
