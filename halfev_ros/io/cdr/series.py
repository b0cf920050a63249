# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Vectorised CDR encoders: a whole series of messages of one topic at once.

The offline runner writes tens of thousands of messages per second of sim time,
far more than ``rclpy.serialization.serialize_message`` can produce from Python
objects. The messages on the fast topics have a fixed layout, so a whole series
of them is encoded at once with numpy: every encoder here takes a series of
values (one row per message) and returns a ``(n, size)`` ``uint8`` array whose
rows are the serialized messages (the wire format of
:mod:`halfev_ros.io.cdr.layout`).
"""

import numpy as np
import numpy.typing as npt

from halfev_ros.io.cdr.layout import EMPTY_LAYOUT, ENCAPSULATION, MultiArrayLayout


def _rows(values, dtype):
    arr = np.asarray(values, dtype=dtype)
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != 2:
        raise ValueError(f"expected a (messages, elements) array, got shape {arr.shape}")
    return np.ascontiguousarray(arr)


def _with_prefix(prefix, payload):
    n = payload.shape[0]
    out = np.empty((n, len(prefix) + payload.shape[1]), dtype=np.uint8)
    out[:, :len(prefix)] = np.frombuffer(prefix, dtype=np.uint8)
    out[:, len(prefix):] = payload
    return out


def float64(values: npt.ArrayLike) -> npt.NDArray[np.uint8]:
    """Encode ``std_msgs/msg/Float64`` messages.

    :param values: 1-D array of ``data`` values, one per message (any unit).
    :returns: ``(n, 12)`` uint8 array, one serialized message per row.
    """
    data = np.ascontiguousarray(np.asarray(values, dtype="<f8").reshape(-1))
    body = data.view(np.uint8).reshape(-1, 8)
    return _with_prefix(ENCAPSULATION, body)


def float64_multiarray(values: npt.ArrayLike,
                       layout: MultiArrayLayout = EMPTY_LAYOUT) -> npt.NDArray[np.uint8]:
    """Encode ``std_msgs/msg/Float64MultiArray`` messages with a fixed layout.

    :param values: ``(n, k)`` array, row i is ``data`` of message i (1-D means k = 1).
    :param layout: :class:`MultiArrayLayout` shared by all messages (default: empty).
    :returns: ``(n, size)`` uint8 array, one serialized message per row.
    """
    data = _rows(values, "<f8")
    body = data.view(np.uint8).reshape(data.shape[0], -1)
    return _with_prefix(layout.prefix(data.shape[1], 8), body)


def uint8_multiarray(values: npt.ArrayLike,
                     layout: MultiArrayLayout = EMPTY_LAYOUT) -> npt.NDArray[np.uint8]:
    """Encode ``std_msgs/msg/UInt8MultiArray`` messages with a fixed layout.

    :param values: ``(n, k)`` array of integers 0..255, row i is ``data`` of message i.
    :param layout: :class:`MultiArrayLayout` shared by all messages (default: empty).
    :returns: ``(n, size)`` uint8 array, one serialized message per row.
    """
    arr = np.asarray(values)
    if arr.size and (arr.min() < 0 or arr.max() > 255):
        raise ValueError("UInt8MultiArray data must be integers in 0..255")
    data = _rows(arr, np.uint8)
    return _with_prefix(layout.prefix(data.shape[1], 1), data)


def clock(time_ns: npt.ArrayLike) -> npt.NDArray[np.uint8]:
    """Encode ``rosgraph_msgs/msg/Clock`` messages.

    :param time_ns: 1-D array of sim times in integer nanoseconds (>= 0).
    :returns: ``(n, 12)`` uint8 array, one serialized message per row.
    """
    t = np.asarray(time_ns, dtype=np.int64).reshape(-1)
    body = np.empty(t.shape[0], dtype=[("sec", "<i4"), ("nanosec", "<u4")])
    body["sec"] = t // 1_000_000_000
    body["nanosec"] = t % 1_000_000_000
    return _with_prefix(ENCAPSULATION, body.view(np.uint8).reshape(-1, 8))
