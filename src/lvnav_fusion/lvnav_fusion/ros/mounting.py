"""How a sensor is mounted: the rotation of its frame relative to ``base_link`` (no rclpy).

Configuration ``fusion.<input>.mount_roll_deg``, ``mount_pitch_deg``, ``mount_yaw_deg``
(``sensor_msgs/Imu`` inputs: ``gyro``, ``compass``, ``gps_heading``), as ``tf2_ros
static_transform_publisher x y z yaw pitch roll base_link imu_link`` takes it: ``R =
Rz(yaw) Ry(pitch) Rx(roll)``, a vector ``v_s`` in the sensor frame is ``R v_s`` in
``base_link``. The yaw rate is the angular velocity about ``base_link``'s z axis; the
orientation of ``base_link`` is ``q_sensor * q_mount^-1`` (what robot_localization does
with the ``base_link -> imu_link`` transform). The translation does not matter to a
planar filter's rates and headings.

A Clearpath Husky's IMU in ``data/bags/husky_gps_imu_odom`` is mounted ``+90`` deg about
x, then ``-90`` deg about z (robot_localization's test of that bag: ``base_link ->
imu_link`` yaw -pi/2, roll pi/2): ``mount_roll_deg: 90, mount_yaw_deg: -90``. Without it
its orientation gives a yaw 90 degrees off (and its rate about z is the roll rate).

When ``/tf_static`` publishes a chain ``base_link -> ... -> <frame>`` for the
``header.frame_id`` of an input's message, that rotation (the chain composed,
:class:`StaticMounts`) is the mount and wins over the parameters (as robot_localization,
which uses only the TF tree); the parameters are the fallback (no ``/tf_static``, a frame
not below ``base_link``, or messages before the transform arrived). One rule for
``ekf_node`` (``/tf_static`` subscribed) and ``lvnav fuse`` (the bag's ``/tf_static``, in
bag order): :class:`TfStaticMounts`, which hands the mount to :meth:`Mount.from_config`
under the key ``fusion.<input>.mount`` (:data:`TF_MOUNT_KEY`); :func:`transforms_of`
turns a ``tf2_msgs/TFMessage`` (rclpy's or rosbags') into plain values. A static transform with a
quaternion whose squared norm is more than 0.01 from 1 (tf2's own test), a NaN or inf,
an empty frame name or a frame that is its own parent is refused with a reason
(:func:`static_transform_problem`).

Degrees only in the configuration; the functions take radians and unit quaternions
``(x, y, z, w)`` (ROS order).
"""

from __future__ import annotations

import math
from collections import ChainMap
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any

import numpy as np

from lvnav_sim.config import derived

__all__ = ['MOUNTED_READERS', 'TF_MOUNT_KEY', 'TF_STATIC_INPUT', 'Mount', 'StaticMounts',
           'TfStaticMounts', 'input_prefix', 'quaternion_multiply',
           'static_transform_problem', 'transforms_of']

Quaternion = tuple[float, float, float, float]
_IDENTITY: Quaternion = (0.0, 0.0, 0.0, 1.0)
TF_MOUNT_KEY = 'fusion.{name}.mount'      # a Mount from /tf_static, over the parameters
_MAX_CHAIN = 64                          # frames between base_link and a sensor, at most
#: The input readers (``ros/inputs.py``) that rotate by a mount (``sensor_msgs/Imu``).
MOUNTED_READERS = ('imu_angular_velocity', 'imu_orientation')
TF_STATIC_INPUT = 'tf_static'            # the input name refused transforms are counted under
Transform = tuple[str, str, tuple[float, float, float], Quaternion]  # parent, child, t, q


def quaternion_multiply(a: Quaternion, b: Quaternion) -> Quaternion:
    """Hamilton product ``a * b`` of ``(x, y, z, w)`` quaternions."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz)


def _quaternion_from_rpy(roll: float, pitch: float, yaw: float) -> Quaternion:
    """``Rz(yaw) Ry(pitch) Rx(roll)`` as a quaternion (tf2's ``setRPY``)."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
            cr * cp * cy + sr * sp * sy)


@dataclass(frozen=True)
class Mount:
    """The rotation of a sensor's frame relative to ``base_link`` (module docstring)."""

    q: Quaternion = _IDENTITY
    _rows: tuple[tuple[float, float, float], ...] = field(init=False, repr=False,
                                                          compare=False)

    def __post_init__(self) -> None:
        x, y, z, w = self.q
        object.__setattr__(self, '_rows', (
            (1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)),
            (2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)),
            (2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y))))

    @classmethod
    def from_rpy(cls, roll_rad: float, pitch_rad: float, yaw_rad: float) -> Mount:
        """From roll, pitch, yaw (rad): ``R = Rz(yaw) Ry(pitch) Rx(roll)``."""
        if roll_rad == pitch_rad == yaw_rad == 0.0:
            return cls()
        return cls(_quaternion_from_rpy(roll_rad, pitch_rad, yaw_rad))

    @classmethod
    def from_config(cls, cfg: Mapping[str, Any], name: str) -> Mount:
        """The mount from ``/tf_static`` (``fusion.<name>.mount``, a Mount) when ``cfg``
        has one, else ``fusion.<name>.mount_{roll,pitch,yaw}_deg`` (identity when
        ``name`` has none). A :class:`~lvnav_sim.config.Config` is immutable: its mounts
        are read once (read for every Imu message; a missing key raises inside it)."""
        return derived(cfg, ('mount', name), lambda c: cls._of(c, name))

    @classmethod
    def _of(cls, cfg: Mapping[str, Any], name: str) -> Mount:
        try:
            return cfg[TF_MOUNT_KEY.format(name=name)]
        except KeyError:
            pass
        try:
            degrees = tuple(float(cfg[f'fusion.{name}.mount_{a}_deg'])
                            for a in ('roll', 'pitch', 'yaw'))
        except KeyError:
            return cls()
        return _mount_deg(*degrees)

    @property
    def identity(self) -> bool:
        """Whether the sensor is aligned with ``base_link``."""
        return self.q == _IDENTITY

    def matrix(self) -> np.ndarray:
        """``R`` (3x3): sensor-frame vectors to ``base_link``."""
        return np.array(self._rows)

    def rate_in_base(self, wx: float, wy: float, wz: float) -> tuple[float, float, float]:
        """An angular velocity measured in the sensor frame, in ``base_link`` (rad/s;
        plain floats: a few hundred nanoseconds per message)."""
        a, b, c = self._rows
        return (a[0] * wx + a[1] * wy + a[2] * wz, b[0] * wx + b[1] * wy + b[2] * wz,
                c[0] * wx + c[1] * wy + c[2] * wz)

    def base_orientation(self, q_sensor: Quaternion) -> Quaternion:
        """The orientation of ``base_link`` from the sensor's: ``q_s * q_mount^-1``."""
        if self.identity:
            return q_sensor
        x, y, z, w = self.q
        return quaternion_multiply(q_sensor, (-x, -y, -z, w))


@lru_cache(maxsize=64)
def _mount_deg(roll_deg: float, pitch_deg: float, yaw_deg: float) -> Mount:
    """The mount of roll, pitch, yaw in degrees (cached: read for every message)."""
    return Mount.from_rpy(math.radians(roll_deg), math.radians(pitch_deg),
                          math.radians(yaw_deg))


def static_transform_problem(parent: str, child: str, translation: tuple[float, ...],
                             q: Quaternion) -> str | None:
    """Why a static transform cannot be used (a reason for the counts), or None:
    ``non_finite`` (NaN or inf), ``denormalized_quaternion`` (``|q|^2`` more than 0.01
    from 1, tf2's test), ``bad_frame`` (an empty frame name, or a frame its own parent)."""
    if not all(math.isfinite(v) for v in (*translation, *q)):
        return 'non_finite'
    if abs(sum(v * v for v in q) - 1.0) > 0.01:
        return 'denormalized_quaternion'
    if not parent.strip('/') or not child.strip('/') or parent.strip('/') == child.strip('/'):
        return 'bad_frame'
    return None


class StaticMounts:
    """The rotations of the static TF tree (``/tf_static``): each child frame's parent
    and rotation ``q_parent_child`` (a vector in the child's frame is ``R v`` in the
    parent's); the mount of a frame is the chain from ``base_link`` composed,
    ``q_base_a * q_a_b * ...``. A later transform of the same child replaces the
    earlier one (tf2's static buffer does the same)."""

    def __init__(self) -> None:
        self.parent_of: dict[str, tuple[str, Quaternion]] = {}
        self.version = 0                    # transforms stored so far (what caches check)

    def add(self, parent: str, child: str, translation: tuple[float, ...],
            q: Quaternion) -> str | None:
        """Store one transform; return why it is refused (then nothing is stored)."""
        problem = static_transform_problem(parent, child, translation, q)
        if problem:
            return problem
        norm = math.sqrt(sum(v * v for v in q))
        self.parent_of[child.strip('/')] = (parent.strip('/'),
                                            tuple(v / norm for v in q))  # type: ignore[misc]
        self.version += 1
        return None

    def mount_of(self, base_frame: str, frame: str) -> Mount | None:
        """The mount of ``frame`` relative to ``base_frame`` (the static chain composed),
        or None when ``frame`` is not below ``base_frame`` in the static tree."""
        base, frame = base_frame.strip('/'), frame.strip('/')
        q: Quaternion = _IDENTITY
        seen = 0
        while frame != base:
            link = self.parent_of.get(frame)
            seen += 1
            if link is None or seen > _MAX_CHAIN:      # not below base_link, or a loop
                return None
            frame, q_link = link
            q = quaternion_multiply(q_link, q)
        return None if seen == 0 else Mount(q)


def input_prefix(spec: Any) -> str:
    """The configuration prefix of an input's per-input keys (an ``Input`` whose
    ``topic_key`` is ``fusion.gyro.topic`` -> ``gyro``: ``fusion.gyro.mount_*``,
    ``fusion.gyro.delay_s``)."""
    return spec.topic_key.split('.')[1]


def transforms_of(msg: Any) -> list[Transform]:
    """The transforms of a ``tf2_msgs/TFMessage`` (an rclpy or a rosbags message: the
    same fields) as plain values ``(parent, child, translation, q)``."""
    out: list[Transform] = []
    for tf in msg.transforms:
        t, r = tf.transform.translation, tf.transform.rotation
        out.append((str(tf.header.frame_id), str(tf.child_frame_id),
                    (float(t.x), float(t.y), float(t.z)),
                    (float(r.x), float(r.y), float(r.z), float(r.w))))
    return out


class TfStaticMounts:
    """The mounts ``/tf_static`` gives the ``Imu`` inputs, by one rule for ``ekf_node``
    and ``lvnav fuse`` (module docstring): the static tree (:class:`StaticMounts`) of
    the transforms seen so far, and the configuration an input's message is read with."""

    def __init__(self, base_frame: str = 'base_link') -> None:
        self.tree = StaticMounts()
        self.base_frame = base_frame
        self.used: dict[str, str] = {}          # input prefix -> frame its mount came from
        self._said: set[tuple[str, str]] = set()
        # (input, frame) -> (cfg, tree version, the configuration read with): the mount of
        # a frame changes only with the tree, so it is composed once per transform stored
        self._configs: dict[tuple[str, str], tuple[Any, int, Mapping[str, Any]]] = {}

    def add(self, transforms: list[Transform]) -> tuple[list[str], list[tuple[str, str]]]:
        """Store transforms; ``(stored 'parent -> child', refused (reason, text))``."""
        stored: list[str] = []
        refused: list[tuple[str, str]] = []
        for parent, child, translation, q in transforms:
            problem = self.tree.add(parent, child, translation, q)
            if problem:
                refused.append((problem, f'tf_static {parent} -> {child}: {problem}'))
            else:
                stored.append(f'{parent} -> {child}')
        return stored, refused

    def config_for(self, spec: Any, frame: str, cfg: Mapping[str, Any]
                   ) -> tuple[Mapping[str, Any], str | None]:
        """The configuration input ``spec`` (a ``sensors.base.Input``) reads a message of
        ``frame`` with: ``cfg`` with the static tree's mount over the ``mount_*_deg``
        parameters when ``frame`` is below the base frame, else ``cfg``; and, the first
        time an input and frame take a mount from the tree, a line saying which (the
        answer is kept until the tree or ``cfg`` changes: read for every message)."""
        if not self.tree.parent_of or spec is None or spec.reader not in MOUNTED_READERS:
            return cfg, None
        key = (spec.name, frame)
        hit = self._configs.get(key)
        if hit is not None and hit[0] is cfg and hit[1] == self.tree.version:
            return hit[2], None
        mount = self.tree.mount_of(self.base_frame, frame)
        name = input_prefix(spec)
        note = None
        if mount is None:
            out: Mapping[str, Any] = cfg
        else:
            out = ChainMap({TF_MOUNT_KEY.format(name=name): mount}, cfg)
            if (name, frame) not in self._said:
                self._said.add((name, frame))
                self.used[name] = frame
                note = (f'{name}: mount of {frame!r} from /tf_static (q = {mount.q}); it '
                        f'wins over fusion.{name}.mount_*_deg '
                        f'(q = {Mount.from_config(cfg, name).q})')
        if len(self._configs) >= 64:        # frames named by messages: keep it bounded
            self._configs.clear()
        self._configs[key] = (cfg, self.tree.version, out)
        return out, note
