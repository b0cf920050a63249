# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Vectorised CDR decoding: one field of a whole series of messages at once.

The inverse of :mod:`halfev_ros.io.cdr.series` for messages with strings in front
(a ``std_msgs/Header``'s frame_id): the rows of an ``(n, size)`` uint8 array (one
serialized message per row) share one layout when their strings are equal, and
then each later field sits at one offset in every row. :func:`strings_end` finds
that offset once, or says the rows differ (the caller then decodes one at a time).
"""

import numpy as np
import numpy.typing as npt

from halfev_ros.io.cdr.layout import ENCAPSULATION
from halfev_ros.io.cdr.message import (
    BATTERY_MIN_SIZE,
    HEADER_STAMP,
    POSE_TO_TWIST,
    odometry_from_bytes,
)

# CDR: 4-byte encapsulation header, then the body (alignment counts from its start).
CDR_BODY = 4


def aligned(pos: int, n: int) -> int:
    """Offset ``pos`` (in the serialized message) moved up to an ``n``-byte boundary."""
    return pos + (-(pos - CDR_BODY)) % n


def strings_end(rows: npt.NDArray[np.uint8], pos: int, count: int = 1) -> int | None:
    """Offset just after ``count`` CDR strings starting at ``pos``, when every row holds
    the same strings there (length and bytes), each of at least its terminating zero;
    None when they differ or run past the rows."""
    if not rows.shape[0]:
        return None
    width = rows.shape[1]
    for _ in range(count):
        pos = aligned(pos, 4)
        if pos + 4 > width:
            return None
        n = int(rows[0, pos:pos + 4].view("<u4")[0])
        end = pos + 4 + n
        if n < 1 or end > width or not np.array_equal(
                rows[:, pos:end], np.broadcast_to(rows[0, pos:end], (rows.shape[0], n + 4))):
            return None
        pos = end
    return pos


def column(rows: npt.NDArray[np.uint8], pos: int, dtype: str) -> npt.NDArray[np.float64]:
    """The little-endian field of type ``dtype`` (``"<f4"``, ``"<f8"``) at offset ``pos``
    of every row, as float64 values (float32 ones converted exactly)."""
    size = np.dtype(dtype).itemsize
    return np.ascontiguousarray(rows[:, pos:pos + size]).view(dtype).reshape(-1).astype(
        np.float64)


def odometry_columns(rows: npt.NDArray[np.uint8]
                     ) -> tuple[str, str, npt.NDArray[np.float64], npt.NDArray[np.float64]] | None:
    """``(frame_id, child_frame_id, position_x, linear_x)`` (m, m/s per row) of serialized
    ``nav_msgs/msg/Odometry`` rows, exactly as :func:`~.message.odometry_from_bytes` reads
    each; None unless every row is little-endian with the same frame ids."""
    if not rows.shape[0] or not np.all(rows[:, :CDR_BODY] == np.frombuffer(ENCAPSULATION,
                                                                            np.uint8)):
        return None
    first = odometry_from_bytes(rows[0].tobytes())
    end = strings_end(rows, HEADER_STAMP.size, 2)
    if first is None or end is None:
        return None
    pos = aligned(end, 8)
    if pos + POSE_TO_TWIST + 8 > rows.shape[1]:
        return None
    return first[1], first[2], column(rows, pos, "<f8"), column(rows, pos + POSE_TO_TWIST, "<f8")


def battery_voltage_column(rows: npt.NDArray[np.uint8]) -> npt.NDArray[np.float64] | None:
    """``voltage`` [V] per row of serialized ``sensor_msgs/msg/BatteryState`` rows, exactly
    as :func:`~.message.battery_voltage_from_bytes` reads each; None unless every row is
    little-endian CDR with a frame_id of the same length."""
    width = rows.shape[1]
    if not rows.shape[0] or width < BATTERY_MIN_SIZE or not np.all(rows[:, 1] & 1):
        return None
    at = HEADER_STAMP.size
    n = np.ascontiguousarray(rows[:, at:at + 4]).view("<u4").reshape(-1)
    if np.any(n != n[0]):
        return None
    pos = aligned(at + 4 + int(n[0]), 4)
    if pos + 4 > width:
        return None
    return column(rows, pos, "<f4")
