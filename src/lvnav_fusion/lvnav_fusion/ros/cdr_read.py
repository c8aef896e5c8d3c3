"""Direct decoders of the input messages ``ekf_node`` takes most often (no rclpy): the
CDR bytes rmw writes (XCDR1, little endian) read with ``struct`` into the same rosbags
message objects rosbags' generic decoder returns (``lvnav_sim.bagio`` typestore; float64
arrays, as its, read-only ``np.frombuffer`` views of the bytes).

rosbags' decoder takes ~50-150 us for an ``Imu``, a ``NavSatFix`` or a ``JointState`` in
a callback after 20 ms of idle (the node's case: its code is no longer in the CPU's
caches), ahead of the gyro sample of the same stamp; these take a few. Each returns None
for anything but well-formed little-endian bytes of exactly the expected size (the
caller then lets rosbags decide, and raise for bad bytes). The tests compare every
decoder with rosbags on messages of every shape.
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from functools import lru_cache
from typing import Any, NamedTuple

import numpy as np

__all__ = ['DECODERS', 'decode']

_ENCAPSULATION = b'\x00\x01\x00\x00'       # CDR, little endian
_HEAD = struct.Struct('<iII')               # stamp sec, nanosec, length of frame_id (with NUL)
_U32 = struct.Struct('<I')
_XYZ = struct.Struct('<3d')
_F64 = np.dtype('<f8')
# Imu after the header (8-aligned): orientation (4 doubles), its covariance (9), angular
# velocity (3), covariance (9), linear acceleration (3), covariance (9). The scalars are
# read with struct (the covariances skipped: 72 pad bytes each), the covariances as arrays
# (at bytes 32, 128 and 224).
_IMU_SIZE = 37 * 8
_IMU_SCALARS = struct.Struct('<4d72x3d72x3d')
_FIX = struct.Struct('<3d')                 # latitude, longitude, altitude (then 9 doubles)
_FIX_SIZE = 12 * 8


class _Classes(NamedTuple):
    """The rosbags message classes the decoders build (looked up once, not per message)."""

    time: Any
    header: Any
    vector3: Any
    quaternion: Any
    vector3_stamped: Any
    imu: Any
    navsat_status: Any
    navsat_fix: Any
    joint_state: Any


@lru_cache(maxsize=1)
def _store() -> Any:
    """The rosbags typestore of the node's messages (one, shared with ``ros.adapters``:
    its classes are the messages' types)."""
    from lvnav_sim.bagio import jazzy_typestore

    return jazzy_typestore()


@lru_cache(maxsize=1)
def _classes() -> _Classes:
    T = _store().types
    return _Classes(*(T[name] for name in (
        'builtin_interfaces/msg/Time', 'std_msgs/msg/Header', 'geometry_msgs/msg/Vector3',
        'geometry_msgs/msg/Quaternion', 'geometry_msgs/msg/Vector3Stamped',
        'sensor_msgs/msg/Imu', 'sensor_msgs/msg/NavSatStatus', 'sensor_msgs/msg/NavSatFix',
        'sensor_msgs/msg/JointState')))


def _aligned(pos: int, n: int) -> int:
    """``pos`` (bytes from the buffer's start) rounded up to ``n``, counted after the
    4-byte encapsulation."""
    return 4 + ((pos - 4 + n - 1) & ~(n - 1))


def _string(data: bytes, pos: int) -> tuple[str, int] | None:
    """The CDR string at ``pos`` (4-aligned length with the NUL, bytes, NUL) and the
    position after it; None when it does not fit or is not UTF-8 with its NUL."""
    if pos + 4 > len(data):
        return None
    (n,) = _U32.unpack_from(data, pos)
    end = pos + 4 + n
    if n < 1 or end > len(data) or data[end - 1] != 0:
        return None
    try:
        return data[pos + 4:end - 1].decode(), end
    except UnicodeDecodeError:
        return None


def _header(data: bytes, C: _Classes) -> tuple[Any, int] | None:
    """The ``std_msgs/Header`` and the position after it."""
    if len(data) < 16 or data[:4] != _ENCAPSULATION:
        return None
    sec, nsec, _ = _HEAD.unpack_from(data, 4)
    frame = _string(data, 12)
    if frame is None:
        return None
    return C.header(C.time(sec, nsec), frame[0]), frame[1]


def _header_and_body(data: bytes, size: int, C: _Classes) -> tuple[Any, int] | None:
    """The header and the position of the rest of a message whose rest is exactly
    ``size`` bytes of float64 fields (8-aligned), or None when the length is not that."""
    head = _header(data, C)
    if head is None:
        return None
    at = _aligned(head[1], 8)
    if len(data) != at + size:
        return None
    return head[0], at


def _vector3_stamped(data: bytes) -> Any | None:
    """``geometry_msgs/Vector3Stamped``."""
    C = _classes()
    read = _header_and_body(data, _XYZ.size, C)
    if read is None:
        return None
    return C.vector3_stamped(read[0], C.vector3(*_XYZ.unpack_from(data, read[1])))


def _f64s(data: bytes, at: int, n: int) -> np.ndarray:
    """``n`` float64 at ``at`` as an array over ``data`` (read-only, as rosbags' decoder
    gives them)."""
    return np.frombuffer(data, _F64, n, at)


def _imu(data: bytes) -> Any | None:
    """``sensor_msgs/Imu``."""
    C = _classes()
    read = _header_and_body(data, _IMU_SIZE, C)
    if read is None:
        return None
    header, at = read
    v = _IMU_SCALARS.unpack_from(data, at)
    vector = C.vector3
    return C.imu(header, C.quaternion(*v[0:4]), _f64s(data, at + 32, 9), vector(*v[4:7]),
                 _f64s(data, at + 128, 9), vector(*v[7:10]), _f64s(data, at + 224, 9))


def _navsat_fix(data: bytes) -> Any | None:
    """``sensor_msgs/NavSatFix``."""
    C = _classes()
    head = _header(data, C)
    if head is None:
        return None
    header, pos = head
    service_at = _aligned(pos + 1, 2)
    at = _aligned(service_at + 2, 8)
    if len(data) != at + _FIX_SIZE + 1:
        return None
    status = struct.unpack_from('<b', data, pos)[0]
    service = struct.unpack_from('<H', data, service_at)[0]
    lat, lon, alt = _FIX.unpack_from(data, at)
    return C.navsat_fix(header, C.navsat_status(status, service), lat, lon, alt,
                        _f64s(data, at + 24, 9), data[-1])


def _doubles(data: bytes, pos: int) -> tuple[np.ndarray, int] | None:
    """A CDR ``float64[]`` at ``pos`` and the position after it."""
    pos = _aligned(pos, 4)
    if pos + 4 > len(data):
        return None
    (n,) = _U32.unpack_from(data, pos)
    at = _aligned(pos + 4, 8) if n else pos + 4
    end = at + 8 * n
    if end > len(data):
        return None
    return _f64s(data, at, n), end


def _joint_state(data: bytes) -> Any | None:
    """``sensor_msgs/JointState``."""
    C = _classes()
    head = _header(data, C)
    if head is None:
        return None
    header, pos = head
    pos = _aligned(pos, 4)
    if pos + 4 > len(data):
        return None
    (count,) = _U32.unpack_from(data, pos)
    pos += 4
    if count > len(data):
        return None
    names = []
    for _ in range(count):
        item = _string(data, _aligned(pos, 4))
        if item is None:
            return None
        names.append(item[0])
        pos = item[1]
    arrays = []
    for _ in range(3):              # position, velocity, effort
        item = _doubles(data, pos)
        if item is None:
            return None
        arrays.append(item[0])
        pos = item[1]
    if pos != len(data):
        return None
    return C.joint_state(header, names, *arrays)


#: Message type -> its direct decoder.
DECODERS: dict[str, Callable[[bytes], Any | None]] = {
    'geometry_msgs/msg/Vector3Stamped': _vector3_stamped,
    'sensor_msgs/msg/Imu': _imu,
    'sensor_msgs/msg/NavSatFix': _navsat_fix,
    'sensor_msgs/msg/JointState': _joint_state,
}


def decode(data: bytes, msgtype: str) -> Any | None:
    """The rosbags message of ``data`` when a direct decoder reads it, else None."""
    decoder = DECODERS.get(msgtype)
    return None if decoder is None else decoder(data)
