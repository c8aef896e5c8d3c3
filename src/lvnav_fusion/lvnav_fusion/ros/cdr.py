"""A small CDR writer (XCDR1, little endian: what rosbags and rmw write) for the messages
``ekf_node`` publishes after every input, encoded directly (a few microseconds; rosbags'
serializer takes ~100 us for a TFMessage or a DiagnosticArray). The tests compare every
encoder with rosbags' serializer byte for byte. No rclpy.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from typing import Any

__all__ = ['CdrWriter', 'Status', 'diagnostic_array_cdr']

#: One ``diagnostic_msgs/DiagnosticStatus``: level, name, message, hardware_id and the
#: key/value strings.
Status = tuple[int, str, str, str, Sequence[tuple[str, str]]]


_U32 = struct.Struct('<I')
_ZEROS = tuple(b'\x00' * n for n in range(8))     # the padding before an n-aligned field


class CdrWriter:
    """Appends CDR fields; alignment counted from after the 4-byte encapsulation."""

    def __init__(self) -> None:
        self.buf = bytearray(b'\x00\x01\x00\x00')

    def align(self, n: int) -> None:
        self.buf.extend(b'\x00' * (-(len(self.buf) - 4) % n))

    def pack(self, fmt: str, *values: Any) -> None:
        self.align(struct.calcsize(fmt[-1]))     # one element type per call
        self.buf.extend(struct.pack('<' + fmt, *values))

    def string(self, text: str) -> None:
        data = text.encode() + b'\x00'
        buf = self.buf                   # (pack('I', ...) inline: the most frequent call)
        buf.extend(_ZEROS[-(len(buf) - 4) % 4])
        buf.extend(_U32.pack(len(data)))
        buf.extend(data)

    def header(self, t_ns: int, frame: str) -> None:
        sec, nsec = divmod(int(t_ns), 1_000_000_000)
        self.pack('iI', sec, nsec)
        self.string(frame)


def diagnostic_array_cdr(t_ns: int, frame: str, statuses: Sequence[Status]) -> bytes:
    """CDR of a ``diagnostic_msgs/msg/DiagnosticArray``."""
    out = CdrWriter()
    out.header(t_ns, frame)
    out.pack('I', len(statuses))
    for level, name, message, hardware_id, values in statuses:
        out.pack('B', level)
        out.string(name)
        out.string(message)
        out.string(hardware_id)
        out.pack('I', len(values))
        for key, value in values:
            out.string(key)
            out.string(value)
    return bytes(out.buf)
