"""The fused estimate as REP-105 TF (``/tf``) and as a fused fix (``/lvnav/fusion/fix``).

One code path for ``ekf_node`` (publishes the bytes) and ``lvnav fuse --out`` (writes
them to the bag), no rclpy:

- ``/tf`` (``tf2_msgs/msg/TFMessage``), one message per estimate with
  ``odom -> base_link`` (continuous dead reckoning,
  :class:`lvnav_fusion.estimator.odom_frame.OdomFrame`) and ``map -> odom`` (takes every
  correction: ``map -> odom -> base_link`` is the fused pose). ``map -> odom`` is not
  sent while the estimate has no absolute position (:func:`has_absolute_position`: an
  estimate whose ``frame`` is ``'odom'``, the filter started without a fix; an estimate
  without ``frame`` is in ``map``): publishing an identity there would claim the vehicle
  is at the datum, and a TF consumer would show it there; without the transform a
  ``map -> base_link`` lookup says so plainly. Meanwhile ``/lvnav/fusion/odometry`` is
  the ``odom`` pose in ``odom_frame``. Frame names and on/off: :class:`TfSettings`
  (robot_localization's parameter names).
- ``/lvnav/fusion/fix`` (``sensor_msgs/msg/NavSatFix``, as navsat_transform's
  ``gps/filtered``): the estimated position converted to WGS-84 at the datum
  (:func:`lvnav_sim.frames.geodetic_from_enu`, the inverse of the conversion of the
  input fixes), altitude that of the datum (the filter is planar), covariance ENU
  (``[0:2, 0:2]`` = the filter's ``px, py`` block, up 1e6 m^2: not estimated), type
  ``COVARIANCE_TYPE_KNOWN``, status ``STATUS_FIX``, service GPS, ``frame_id`` the
  ``base_link`` frame.

``/tf_static`` (read for the sensor mounts, :mod:`lvnav_fusion.ros.mounting`): its topic,
and the QoS tf2_ros uses on both topics (:func:`tf_static_qos`, :func:`tf_qos`: rclpy is
imported only by these and :func:`tf_message_class`, which the node calls).

The CDR bytes are encoded directly (a few microseconds; rosbags' serializer takes ~110 us
for a TFMessage); the tests compare them with rosbags' serializer.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Mapping
from dataclasses import dataclass, replace
from functools import lru_cache
from typing import Any

from lvnav_fusion.estimator.fusion import Estimate
from lvnav_fusion.estimator.odom_frame import OdomFrame, Pose2, map_to_odom
from lvnav_fusion.ros.cdr import CdrWriter
from lvnav_sim.config import ConfigError
from lvnav_sim.frames import geodetic_from_enu, heading_to_yaw, yaw_to_heading

__all__ = ['FIX_TOPIC', 'TF_STATIC_TOPIC', 'TF_TOPIC', 'FusionFrames', 'TfSettings',
           'has_absolute_position', 'navsat_fix_cdr', 'tf_message_cdr', 'tf_message_class',
           'tf_qos', 'tf_static_qos']

TF_TOPIC = '/tf'
TF_STATIC_TOPIC = '/tf_static'
FIX_TOPIC = '/lvnav/fusion/fix'
TF_TYPE = 'tf2_msgs/msg/TFMessage'
FIX_TYPE = 'sensor_msgs/msg/NavSatFix'
NOT_ESTIMATED_M2 = 1.0e6           # variance of what the planar filter does not estimate
_COVARIANCE_TYPE_KNOWN = 3
_STATUS_FIX = 0
_SERVICE_GPS = 1


def tf_message_class(parameter: str = 'publish_tf') -> Any:
    """``tf2_msgs.msg.TFMessage``; ConfigError (one line, exit 2) when it is missing."""
    try:
        from tf2_msgs.msg import TFMessage
    except ImportError as exc:
        raise ConfigError(f'{parameter}: tf2_msgs is not importable ({exc}); `make build` '
                          f'builds it (ifaces/tf2_msgs), or set {parameter}:=false') from exc
    return TFMessage


def tf_static_qos() -> Any:
    """tf2_ros's static broadcaster QoS: reliable, transient local, depth 1."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


def tf_qos() -> Any:
    """tf2_ros's publisher QoS for /tf: reliable, volatile, depth 100."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


@dataclass(frozen=True)
class TfSettings:
    """Node parameters of the TF and fix outputs (robot_localization's names)."""

    publish_tf: bool = True
    map_frame: str = 'map'
    odom_frame: str = 'odom'
    base_link_frame: str = 'base_link'
    world_frame: str = 'map'             # the frame of /lvnav/fusion/odometry's pose
    publish_filtered_gps: bool = True    # /lvnav/fusion/fix

    @classmethod
    def pop_from(cls, overrides: dict[str, Any]) -> TfSettings:
        """Take these parameters out of ``overrides`` (the node's parameter values);
        ConfigError naming the parameter when one is bad."""
        values: dict[str, Any] = {}
        for name in ('publish_tf', 'publish_filtered_gps'):
            value = overrides.pop(name, getattr(cls, name))
            if not isinstance(value, bool):
                raise ConfigError(f'{name}: expected true or false, got {value!r}')
            values[name] = value
        for name in ('map_frame', 'odom_frame', 'base_link_frame'):
            value = overrides.pop(name, getattr(cls, name))
            if not isinstance(value, str) or not value.strip() or value != value.strip():
                raise ConfigError(f'{name}: expected a frame name, got {value!r}')
            values[name] = value
        frames = [values[n] for n in ('map_frame', 'odom_frame', 'base_link_frame')]
        if len(set(frames)) < 3:
            raise ConfigError(f'map_frame, odom_frame, base_link_frame: must differ, got '
                              f'{", ".join(frames)}')
        world = overrides.pop('world_frame', values['map_frame'])
        if world not in (values['map_frame'], values['odom_frame']):
            raise ConfigError(f'world_frame: {world!r} is neither map_frame '
                              f"({values['map_frame']!r}) nor odom_frame "
                              f"({values['odom_frame']!r})")
        return cls(world_frame=world, **values)


def has_absolute_position(est: Estimate) -> bool:
    """True unless the estimate is in ``odom`` (``est.frame == 'odom'``: started without a
    fix, :mod:`lvnav_fusion.estimator.startup`)."""
    return getattr(est, 'frame', 'map') != 'odom'


class FusionFrames:
    """Per-estimate outputs: the ``odom`` frame, ``/tf`` and ``/lvnav/fusion/fix`` bytes."""

    def __init__(self, settings: TfSettings | None = None) -> None:
        self.settings = settings or TfSettings()
        self.odom = OdomFrame()

    def advance(self, est: Estimate) -> tuple[Pose2, Pose2]:
        """``(map -> base_link, odom -> base_link)`` at the estimate's stamp (call once per
        published estimate, in stamp order)."""
        theta = est.get('theta')
        yaw = float(heading_to_yaw(theta))
        map_base = Pose2(est.get('px'), est.get('py'), yaw)
        yaw_rate = -(est.omega - est.get('gyro_bias'))   # clockwise + -> CCW +
        odom_base = self.odom.advance(est.stamp, est.get('V'), yaw_rate, yaw)
        return map_base, odom_base

    def tf_cdr(self, map_base: Pose2, odom_base: Pose2, t_ns: int,
               absolute: bool = True) -> bytes:
        """``/tf`` bytes: ``odom -> base_link``, and ``map -> odom`` when ``absolute``
        (:func:`has_absolute_position` of the estimate)."""
        s = self.settings
        transforms = [(t_ns, s.odom_frame, s.base_link_frame, odom_base)]
        if absolute:
            transforms.insert(0, (t_ns, s.map_frame, s.odom_frame,
                                  map_to_odom(map_base, odom_base)))
        return tf_message_cdr(transforms)

    def filter_frame(self, est: Estimate) -> bool:
        """Whether ``/lvnav/fusion/odometry`` is the filter's own estimate in
        ``map_frame`` (it needs no ``odom`` pose: it can go out before :meth:`advance`)."""
        return (self.settings.world_frame != self.settings.odom_frame
                and has_absolute_position(est))

    def odometry_estimate(self, est: Estimate, map_base: Pose2,
                          odom_base: Pose2) -> tuple[str, Estimate]:
        """The frame and the estimate of ``/lvnav/fusion/odometry``: the filter's own in
        ``map_frame``, or with the ``odom`` pose (``world_frame == odom_frame``, or no
        absolute position yet)."""
        if self.filter_frame(est):
            return self.settings.map_frame, est
        x = est.x.copy()
        x[est.names.index('px')], x[est.names.index('py')] = odom_base.x_m, odom_base.y_m
        x[est.names.index('theta')] = float(yaw_to_heading(odom_base.yaw_rad))
        return self.settings.odom_frame, replace(est, x=x)

    def fix_cdr(self, est: Estimate, datum: tuple[float, float, float], t_ns: int) -> bytes:
        """``/lvnav/fusion/fix`` bytes of the estimate (module docstring; only for an
        estimate with an absolute position)."""
        return navsat_fix_cdr(est, datum, t_ns, self.settings.base_link_frame)


_STAMP = struct.Struct('<iI')
_POSE = struct.Struct('<7d')


@lru_cache(maxsize=16)
def _tf_layout(frames: tuple[tuple[str, str], ...]) -> tuple[bytes, tuple[tuple[int, int], ...]]:
    """A TFMessage of these ``(parent, child)`` transforms with zero stamps and poses,
    and the byte offsets of each one's stamp and pose (filled per message)."""
    out = CdrWriter()
    out.pack('I', len(frames))
    offsets = []
    for parent, child in frames:
        out.align(4)
        stamp_at = len(out.buf)
        out.header(0, parent)
        out.string(child)
        out.align(8)
        offsets.append((stamp_at, len(out.buf)))
        out.pack('7d', *(0.0,) * 7)
    return bytes(out.buf), tuple(offsets)


def tf_message_cdr(transforms: list[tuple[int, str, str, Pose2]]) -> bytes:
    """CDR of a ``tf2_msgs/msg/TFMessage`` of planar transforms
    ``(stamp ns, parent frame, child frame, pose)`` (z = 0, rotation about z): the
    numbers packed into the cached layout of its frames (:func:`_tf_layout`)."""
    layout, offsets = _tf_layout(tuple((parent, child) for _, parent, child, _ in transforms))
    buf = bytearray(layout)
    for (t_ns, _, _, pose), (stamp_at, pose_at) in zip(transforms, offsets, strict=True):
        _STAMP.pack_into(buf, stamp_at, *divmod(int(t_ns), 1_000_000_000))
        half = 0.5 * pose.yaw_rad
        _POSE.pack_into(buf, pose_at, pose.x_m, pose.y_m, 0.0, 0.0, 0.0, math.sin(half),
                        math.cos(half))
    return bytes(buf)


def navsat_fix_cdr(est: Estimate, datum: tuple[float, float, float], t_ns: int,
                   frame: str) -> bytes:
    """CDR of the ``sensor_msgs/msg/NavSatFix`` of an estimate (module docstring)."""
    lat, lon, _ = geodetic_from_enu(est.get('px'), est.get('py'), 0.0, *datum)
    i, j = est.names.index('px'), est.names.index('py')
    P = est.P
    cov = (P[i, i], P[i, j], 0.0, P[j, i], P[j, j], 0.0, 0.0, 0.0, NOT_ESTIMATED_M2)
    out = CdrWriter()
    out.header(t_ns, frame)
    out.pack('b', _STATUS_FIX)
    out.pack('H', _SERVICE_GPS)
    out.pack('3d', float(lat), float(lon), float(datum[2]))
    out.pack('9d', *(float(c) for c in cov))
    out.pack('B', _COVARIANCE_TYPE_KNOWN)
    return bytes(out.buf)


def datum_of(cfg: Mapping[str, Any],
             datum: tuple[float, float, float] | None) -> tuple[float, float, float]:
    """The datum the estimate's ENU is at: ``datum`` (first fix) or the configured one."""
    if datum is not None:
        return datum
    return (float(cfg['datum.latitude_deg']), float(cfg['datum.longitude_deg']),
            float(cfg['datum.altitude_m']))
