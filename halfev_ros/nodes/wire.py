"""Serialized (CDR) form of the hot topics, so the per-tick path builds no message objects.

The graph's own publishers send ``hall``, ``phase_currents``, ``duty``,
``gates`` and the Float64 loop topics as raw CDR bytes with an empty
``MultiArrayLayout``; subscribers take raw bytes and decode the fixed layout
with one :mod:`struct` unpack or, for ``hall``, one dictionary lookup
(:data:`HALL_CODE`). Between processes Fast DDS pads a payload to a multiple
of 4 bytes, so the 19-byte ``hall`` message arrives as 20 bytes there; both
forms are known. Anything else (another layout, big-endian data from another
machine) returns None from the fast decoders and is decoded by rclpy's
deserializer, so third-party publishers of the same standard messages still
work. The values carried are the exact doubles, so lockstep results are
unchanged bit for bit.
"""

import struct

from rclpy.serialization import deserialize_message
from std_msgs.msg import Float64, Float64MultiArray, UInt8MultiArray

ENCAPSULATION = b"\x00\x01\x00\x00"   # CDR little endian
# empty layout: dim length 0, data_offset 0, then the data length
_U8_HEAD = struct.Struct("<4sIII")
_F64 = struct.Struct("<4sd")
FLOAT64 = _F64   # pack(ENCAPSULATION, value) is a serialized Float64
_F64N = {n: struct.Struct(f"<4sIIII{n}d") for n in (3, 6)}
FLOAT64_ARRAY = _F64N   # [n].pack(ENCAPSULATION, 0, 0, n, 0, *values): a Float64MultiArray, empty layout


def float64_bytes(value):
    return _F64.pack(ENCAPSULATION, value)


def float64_value(data):
    """Value of a serialized Float64."""
    if len(data) == 12 and data[:4] == ENCAPSULATION:
        return _F64.unpack(data)[1]
    return deserialize_message(data, Float64).data


def uint8_triple_bytes(a, b, c):
    return _U8_HEAD.pack(ENCAPSULATION, 0, 0, 3) + bytes((a, b, c))


# the eight possible [HA, HB, HC] messages, indexed by the packed code 4*HA + 2*HB + HC
HALL_BYTES = tuple(uint8_triple_bytes((c >> 2) & 1, (c >> 1) & 1, c & 1) for c in range(8))


# the six valid [HA, HB, HC] messages -> packed code (000, 111 and other layouts take the checked path);
# between processes the 19-byte message arrives padded with a zero byte to a multiple of 4
HALL_CODE = {msg: c for c in range(1, 7) for msg in (HALL_BYTES[c], HALL_BYTES[c] + b"\x00")}


def uint8_values(data):
    """Data of a serialized UInt8MultiArray as a bytes-like sequence of ints."""
    if len(data) in (19, 20) and data[:16] == b"\x00\x01\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x03\x00\x00\x00":
        return data[16:19]
    return bytes(deserialize_message(data, UInt8MultiArray).data)


def float64_array_bytes(values):
    n = len(values)
    return _F64N[n].pack(ENCAPSULATION, 0, 0, n, 0, *values)


_PACK3 = _F64N[3].pack


def float64_triple_bytes(a, b, c):
    """A serialized Float64MultiArray [a, b, c] (empty layout)."""
    return _PACK3(ENCAPSULATION, 0, 0, 3, 0, a, b, c)


# header, empty layout and data length; the 4 alignment bytes before the data are skipped (Fast-CDR
# leaves them uninitialised)
_TRIPLE = struct.Struct("<16s4x3d")
_TRIPLE_HEAD = _F64N[3].pack(ENCAPSULATION, 0, 0, 3, 0, 0.0, 0.0, 0.0)[:16]
_SIX = struct.Struct("<16s4x6d")
_SIX_HEAD = _F64N[6].pack(ENCAPSULATION, 0, 0, 6, 0, *([0.0] * 6))[:16]


def float64_triple(data):
    """(a, b, c) of a serialized Float64MultiArray of three values with an empty layout, else None."""
    try:
        head, a, b, c = _TRIPLE.unpack(data)
    except struct.error:
        return None
    return (a, b, c) if head == _TRIPLE_HEAD else None


def float64_six(data):
    """The six values of a serialized Float64MultiArray with an empty layout, else None."""
    try:
        fields = _SIX.unpack(data)
    except struct.error:
        return None
    return fields[1:] if fields[0] == _SIX_HEAD else None


def float64_fast(data):
    """Value of a serialized little-endian Float64, else None (then use :func:`float64_value`)."""
    try:
        head, value = _F64.unpack(data)
    except struct.error:
        return None
    return value if head == ENCAPSULATION else None


_STAMP = struct.Struct("<4siI")


def header_stamp_ns(data, msg_type):
    """Header stamp [ns] of a serialized message that starts with a std_msgs/Header."""
    if len(data) >= 12 and data[:4] == ENCAPSULATION:
        _, sec, nanosec = _STAMP.unpack_from(data)
    else:
        stamp = deserialize_message(data, msg_type).header.stamp
        sec, nanosec = stamp.sec, stamp.nanosec
    return sec * 1_000_000_000 + nanosec


def float64_array_values(data, n):
    """Data of a serialized Float64MultiArray; the fast path for an empty layout with ``n`` values."""
    if len(data) == 20 + 8 * n and n in _F64N and data[:4] == ENCAPSULATION:
        fields = _F64N[n].unpack(data)
        if fields[1] == 0 and fields[2] == 0 and fields[3] == n:
            return fields[5:]
    return tuple(deserialize_message(data, Float64MultiArray).data)


def raw_publish(publisher):
    """A function publishing serialized bytes on ``publisher`` with the least Python overhead.

    ``Publisher.publish`` type-checks every call; the graph's hot path only
    sends bytes, so it calls the handle's ``publish_raw`` directly where this
    rclpy has it (nodes are destroyed only after spinning has stopped).
    """
    handle = getattr(publisher, "handle", None)
    fast = getattr(handle, "publish_raw", None)
    return fast if callable(fast) else publisher.publish
