# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""One serialized message at a time: encoders and fast decoders of the standard messages.

Encoders return the exact bytes rclpy's serializer would produce (padding
zero). Decoders take the bytes a raw subscription receives and return the
values for the little-endian, empty-layout form this package publishes, or
None for anything else (another layout, big-endian data from another
machine); the caller then takes a general path, e.g. rclpy's deserializer
(:mod:`halfev_ros.nodes.decode`). No ROS import is needed here, except by
:func:`serialize`.
"""

import struct
from collections.abc import Sequence
from typing import Literal

from halfev_ros.io.cdr.layout import EMPTY_LAYOUT, ENCAPSULATION, MultiArrayLayout

FLOAT64 = struct.Struct("<4sd")         # encapsulation, data
CLOCK = struct.Struct("<4siI")          # encapsulation, sec, nanosec
HEADER_STAMP = CLOCK                    # a std_msgs/Header starts with the stamp, as Clock does
# Float64MultiArray of n values, empty layout: encapsulation, dim length 0, data_offset 0, data
# length n, 4 alignment bytes (zero), the n values
FLOAT64_ARRAY = {n: struct.Struct(f"<4sIIII{n}d") for n in (3, 6)}
# the same for decoding: the first 16 bytes compared at once, the alignment bytes skipped (Fast-CDR
# leaves them uninitialised)
_ARRAY_FROM = {n: struct.Struct(f"<16s4x{n}d") for n in (3, 6)}
_ARRAY_HEAD = {n: FLOAT64_ARRAY[n].pack(ENCAPSULATION, 0, 0, n, 0, *([0.0] * n))[:16]
               for n in (3, 6)}
# UInt8MultiArray of three values, empty layout: encapsulation, dim length 0, data_offset 0,
# data length 3
UINT8_TRIPLE_HEAD = ENCAPSULATION + struct.pack("<III", 0, 0, 3)


def float64_bytes(value: float) -> bytes:
    """One serialized ``std_msgs/msg/Float64`` as bytes."""
    return FLOAT64.pack(ENCAPSULATION, value)


def float64_from_bytes(data: bytes) -> float | None:
    """``data`` of a serialized little-endian ``std_msgs/msg/Float64``, else None."""
    try:
        head, value = FLOAT64.unpack(data)
    except struct.error:
        return None
    return value if head == ENCAPSULATION else None


def float64_multiarray_bytes(values: Sequence[float],
                             layout: MultiArrayLayout = EMPTY_LAYOUT) -> bytes:
    """One serialized ``std_msgs/msg/Float64MultiArray`` as bytes (``values`` is its data)."""
    floats = [float(v) for v in values]
    return layout.prefix(len(floats), 8) + struct.pack(f"<{len(floats)}d", *floats)


def _array_decoder(n):
    unpack, head = _ARRAY_FROM[n].unpack, _ARRAY_HEAD[n]

    def decode(data):
        try:
            fields = unpack(data)
        except struct.error:
            return None
        return fields[1:] if fields[0] == head else None
    decode.__doc__ = (f"The {n} values of a serialized ``std_msgs/msg/Float64MultiArray`` with "
                      "an empty layout (a tuple), else None.")
    return decode


float64_triple_from_bytes = _array_decoder(3)
float64_six_from_bytes = _array_decoder(6)
ARRAY_FROM_BYTES = {3: float64_triple_from_bytes, 6: float64_six_from_bytes}


def uint8_multiarray_bytes(values: Sequence[int],
                           layout: MultiArrayLayout = EMPTY_LAYOUT) -> bytes:
    """One serialized ``std_msgs/msg/UInt8MultiArray`` as bytes (``values`` is its data)."""
    return layout.prefix(len(values), 1) + bytes(int(v) for v in values)


def uint8_triple_from_bytes(data: bytes) -> bytes | None:
    """The three values of a serialized ``std_msgs/msg/UInt8MultiArray`` with an empty layout
    (a bytes object), else None. Between processes Fast DDS pads the 19-byte message to a
    multiple of 4 bytes: the 20-byte form is read too."""
    if len(data) in (19, 20) and data[:16] == UINT8_TRIPLE_HEAD:
        return data[16:19]
    return None


def clock_bytes(time_ns: int) -> bytes:
    """One serialized ``rosgraph_msgs/msg/Clock`` for a sim time in integer nanoseconds."""
    sec, nanosec = divmod(int(time_ns), 1_000_000_000)
    return CLOCK.pack(ENCAPSULATION, sec, nanosec)


def clock_time_ns(data: bytes) -> int:
    """Sim time in nanoseconds carried by one serialized ``rosgraph_msgs/msg/Clock``."""
    order: Literal["little", "big"] = "little" if data[1] & 1 else "big"
    sec = int.from_bytes(data[4:8], order, signed=True)
    nanosec = int.from_bytes(data[8:12], order)
    return sec * 1_000_000_000 + nanosec


def header_stamp_ns_from_bytes(data: bytes) -> int | None:
    """Header stamp [ns] of a serialized little-endian message that starts with a
    ``std_msgs/Header`` (e.g. ``sensor_msgs/msg/JointState``), else None."""
    if len(data) >= 12 and data[:4] == ENCAPSULATION:
        _, sec, nanosec = HEADER_STAMP.unpack_from(data)
        return sec * 1_000_000_000 + nanosec
    return None


_U4 = struct.Struct("<I")
_F8 = struct.Struct("<d")
# BatteryState: the stamp, the frame_id length and 4 more bytes at least
BATTERY_MIN_SIZE = 20
POSE_TO_TWIST = 8 * (7 + 36)   # position.x up to twist.linear.x: 7 pose values, 36 covariances


def _cdr_string(data, pos):
    """``(text, next position)`` of the CDR string at ``pos`` (4-aligned in the body)."""
    pos += (-(pos - 4)) % 4
    (n,) = _U4.unpack_from(data, pos)
    if n < 1 or pos + 4 + n > len(data):
        raise ValueError("string runs past the message")
    return data[pos + 4:pos + 3 + n].decode("utf-8"), pos + 4 + n


def odometry_from_bytes(data: bytes) -> tuple[int, str, str, float, float] | None:
    """``(stamp_ns, frame_id, child_frame_id, position_x, linear_x)`` of a serialized
    little-endian ``nav_msgs/msg/Odometry`` (m, m/s), else None (another byte order, a
    truncated message)."""
    try:
        if data[:4] != ENCAPSULATION:
            return None
        _, sec, nanosec = HEADER_STAMP.unpack_from(data)
        frame, pos = _cdr_string(data, 12)
        child, pos = _cdr_string(data, pos)
        pos += (-(pos - 4)) % 8
        (x,) = _F8.unpack_from(data, pos)
        (vx,) = _F8.unpack_from(data, pos + POSE_TO_TWIST)
    except (struct.error, ValueError):   # UnicodeDecodeError is a ValueError
        return None
    return sec * 1_000_000_000 + nanosec, frame, child, x, vx


def battery_voltage_from_bytes(data: bytes) -> float | None:
    """``voltage`` [V] of a serialized ``sensor_msgs/msg/BatteryState`` (a header, then
    float32 voltage), None when the bytes are too short or not little-endian CDR."""
    if len(data) < BATTERY_MIN_SIZE or not data[1] & 1:
        return None
    (n,) = _U4.unpack_from(data, HEADER_STAMP.size)      # frame_id length, after the stamp
    pos = HEADER_STAMP.size + 4 + n
    pos += (-(pos - 4)) % 4                        # float32 alignment from the body start
    if pos + 4 > len(data):
        return None
    return struct.unpack_from("<f", data, pos)[0]


def serialize(msg: object) -> bytes:
    """Serialize any ROS message object with rclpy (needs a ROS 2 Python install)."""
    from rclpy.serialization import serialize_message
    return serialize_message(msg)
