# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""General decoding of the standard messages: the fast form, else rclpy's deserializer.

The nodes decode their hot topics with :mod:`halfev_ros.io.cdr.topics` (one
lookup or unpack); anything else (another layout, big-endian data from
another machine) comes here, so third-party publishers of the same standard
messages still work. The results are what the fast path gives for its form.
Bytes that do not deserialize (malformed CDR, a truncated message) give None:
the caller rejects the message through its guard and goes on.
"""

from collections.abc import Sequence
from typing import Any

from rclpy.serialization import deserialize_message
from std_msgs.msg import Float64, Float64MultiArray, UInt8MultiArray

from halfev_ros.io.cdr.message import (
    ARRAY_FROM_BYTES,
    float64_from_bytes,
    header_stamp_ns_from_bytes,
    uint8_triple_from_bytes,
)


def _deserialized(data: Any, msg_type: type) -> Any:
    """The message of ``data``, or None if the bytes do not deserialize."""
    try:
        return deserialize_message(data, msg_type)
    except Exception:  # noqa: BLE001 - rclpy raises RMWError (or others) for bad bytes
        return None


def float64_data(data: Any) -> float | None:
    """``data`` of a serialized ``std_msgs/msg/Float64`` (None if malformed)."""
    value = float64_from_bytes(data)
    if value is not None:
        return value
    msg = _deserialized(data, Float64)
    return None if msg is None else msg.data


def uint8_data(data: Any) -> Sequence[int] | None:
    """``data`` of a serialized ``std_msgs/msg/UInt8MultiArray`` (a bytes-like sequence of
    ints; None if malformed)."""
    values = uint8_triple_from_bytes(data)
    if values is not None:
        return values
    msg = _deserialized(data, UInt8MultiArray)
    return None if msg is None else bytes(msg.data)


def float64_array_data(data: Any, n: int) -> tuple[float, ...] | None:
    """``data`` of a serialized ``std_msgs/msg/Float64MultiArray`` (a tuple); the fast path
    for an empty layout with ``n`` values, any length otherwise; None if malformed."""
    fast = ARRAY_FROM_BYTES.get(n)
    values = fast(data) if fast is not None else None
    if values is not None:
        return values
    msg = _deserialized(data, Float64MultiArray)
    return None if msg is None else tuple(msg.data)


def header_stamp_ns(data: Any, msg_type: type) -> int | None:
    """Header stamp [ns] of a serialized ``msg_type`` that starts with a ``std_msgs/Header``
    (None if malformed)."""
    t_ns = header_stamp_ns_from_bytes(data)
    if t_ns is None:
        msg = _deserialized(data, msg_type)
        if msg is None:
            return None
        t_ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
    return t_ns
