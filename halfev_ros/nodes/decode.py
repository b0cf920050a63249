# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""General decoding of the standard messages: the fast form, else rclpy's deserializer.

The nodes decode their hot topics with :mod:`halfev_ros.io.cdr.topics` (one
lookup or unpack); anything else (another layout, big-endian data from
another machine) comes here, so third-party publishers of the same standard
messages still work. The results are what the fast path gives for its form.
"""

from rclpy.serialization import deserialize_message
from std_msgs.msg import Float64, Float64MultiArray, UInt8MultiArray

from halfev_ros.io.cdr.message import (ARRAY_FROM_BYTES, float64_from_bytes,
                                       header_stamp_ns_from_bytes, uint8_triple_from_bytes)


def float64_data(data):
    """``data`` of a serialized ``std_msgs/msg/Float64``."""
    value = float64_from_bytes(data)
    return deserialize_message(data, Float64).data if value is None else value


def uint8_data(data):
    """``data`` of a serialized ``std_msgs/msg/UInt8MultiArray`` (a bytes-like sequence of
    ints)."""
    values = uint8_triple_from_bytes(data)
    return bytes(deserialize_message(data, UInt8MultiArray).data) if values is None else values


def float64_array_data(data, n):
    """``data`` of a serialized ``std_msgs/msg/Float64MultiArray`` (a tuple); the fast path
    for an empty layout with ``n`` values, any length otherwise."""
    fast = ARRAY_FROM_BYTES.get(n)
    values = fast(data) if fast is not None else None
    return tuple(deserialize_message(data, Float64MultiArray).data) if values is None else values


def header_stamp_ns(data, msg_type):
    """Header stamp [ns] of a serialized ``msg_type`` that starts with a ``std_msgs/Header``."""
    t_ns = header_stamp_ns_from_bytes(data)
    if t_ns is None:
        stamp = deserialize_message(data, msg_type).header.stamp
        t_ns = stamp.sec * 1_000_000_000 + stamp.nanosec
    return t_ns
