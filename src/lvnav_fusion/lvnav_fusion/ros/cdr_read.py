"""Direct decoders of the input messages ``ekf_node`` takes most often (no rclpy): the
CDR bytes rmw writes (XCDR1, little endian) read with ``struct`` into the same rosbags
message objects rosbags' generic decoder returns (``lvnav_sim.bagio`` typestore).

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
from typing import Any

import numpy as np

__all__ = ['DECODERS', 'decode']

_ENCAPSULATION = b'\x00\x01\x00\x00'       # CDR, little endian
_HEAD = struct.Struct('<iII')               # stamp sec, nanosec, length of frame_id (with NUL)
_U32 = struct.Struct('<I')
_XYZ = struct.Struct('<3d')
_IMU = struct.Struct('<37d')                # orientation, cov, angular velocity, cov, accel, cov
_FIX = struct.Struct('<12d')                # latitude, longitude, altitude, covariance


@lru_cache(maxsize=1)
def _store() -> Any:
    """The rosbags typestore of the node's messages (one, shared with ``ros.adapters``:
    its classes are the messages' types)."""
    from lvnav_sim.bagio import jazzy_typestore

    return jazzy_typestore()


def _types() -> Any:
    return _store().types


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


def _header(data: bytes) -> tuple[Any, int] | None:
    """The ``std_msgs/Header`` and the position after it."""
    if len(data) < 16 or data[:4] != _ENCAPSULATION:
        return None
    sec, nsec, _ = _HEAD.unpack_from(data, 4)
    frame = _string(data, 12)
    if frame is None:
        return None
    T = _types()
    header = T['std_msgs/msg/Header'](T['builtin_interfaces/msg/Time'](sec, nsec), frame[0])
    return header, frame[1]


def _header_and_doubles(data: bytes, body: struct.Struct) -> tuple[Any, tuple] | None:
    """The header and the float64 fields after it of a message whose rest is exactly
    ``body`` (8-aligned), or None when the length is not that."""
    head = _header(data)
    if head is None:
        return None
    header, pos = head
    at = _aligned(pos, 8)
    if len(data) != at + body.size:
        return None
    return header, body.unpack_from(data, at)


def _vector3_stamped(data: bytes) -> Any | None:
    """``geometry_msgs/Vector3Stamped``."""
    read = _header_and_doubles(data, _XYZ)
    if read is None:
        return None
    T = _types()
    return T['geometry_msgs/msg/Vector3Stamped'](read[0], T['geometry_msgs/msg/Vector3'](*read[1]))


def _imu(data: bytes) -> Any | None:
    """``sensor_msgs/Imu``."""
    read = _header_and_doubles(data, _IMU)
    if read is None:
        return None
    header, v = read
    T = _types()
    vector = T['geometry_msgs/msg/Vector3']
    return T['sensor_msgs/msg/Imu'](
        header, T['geometry_msgs/msg/Quaternion'](*v[0:4]), np.array(v[4:13]),
        vector(*v[13:16]), np.array(v[16:25]), vector(*v[25:28]), np.array(v[28:37]))


def _navsat_fix(data: bytes) -> Any | None:
    """``sensor_msgs/NavSatFix``."""
    head = _header(data)
    if head is None:
        return None
    header, pos = head
    service_at = _aligned(pos + 1, 2)
    at = _aligned(service_at + 2, 8)
    if len(data) != at + _FIX.size + 1:
        return None
    status = struct.unpack_from('<b', data, pos)[0]
    service = struct.unpack_from('<H', data, service_at)[0]
    v = _FIX.unpack_from(data, at)
    T = _types()
    return T['sensor_msgs/msg/NavSatFix'](
        header, T['sensor_msgs/msg/NavSatStatus'](status, service), v[0], v[1], v[2],
        np.array(v[3:12]), data[-1])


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
    return np.array(struct.unpack_from(f'<{n}d', data, at)), end


def _joint_state(data: bytes) -> Any | None:
    """``sensor_msgs/JointState``."""
    head = _header(data)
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
    return _types()['sensor_msgs/msg/JointState'](header, names, *arrays)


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
