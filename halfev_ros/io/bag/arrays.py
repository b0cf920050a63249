# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Fast numeric reads: every message of one topic decoded at once with numpy.

The messages of a topic are gathered through the MCAP message indexes
(chunk by chunk, one fancy-indexing step per chunk) and their CDR payloads
decoded column-wise, which is orders of magnitude faster than decoding one
message object at a time for the 10 kHz topics.
"""

import struct
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from halfev_ros.io.bag.base import BagError, BagPath
from halfev_ros.io.bag.payloads import Payloads, read_payloads
from halfev_ros.io.cdr.columns import CDR_BODY, aligned

ARRAY_TYPES = ("std_msgs/msg/Float64", "std_msgs/msg/Float64MultiArray",
               "std_msgs/msg/UInt8MultiArray", "rosgraph_msgs/msg/Clock")

_LITTLE_ENDIAN_FLAG = 1                        # low bit of the encapsulation's second byte
_FLOAT64 = slice(CDR_BODY, CDR_BODY + 8)
_CLOCK_SEC = slice(CDR_BODY, CDR_BODY + 4)
_CLOCK_NANOSEC = slice(CDR_BODY + 4, CDR_BODY + 8)


class TopicArrays(NamedTuple):
    """Samples of one topic: ``time_ns`` ``(n,)`` int64 log times, ``data`` ``(n,)`` or
    ``(n, k)`` values, ``labels`` the layout labels of a multi-array (``()`` if none)."""
    time_ns: np.ndarray
    data: np.ndarray
    labels: tuple

    @property
    def time(self) -> npt.NDArray[np.float64]:
        """Log times in seconds."""
        return self.time_ns * 1e-9


def _parse_multiarray_head(row):
    """(labels, data count, offset of first element) of a serialized multi-array."""
    if row[1] & _LITTLE_ENDIAN_FLAG == 0:
        raise BagError("big-endian CDR is not supported by read_arrays")
    buf = row.tobytes()
    pos = CDR_BODY
    ndims = struct.unpack_from("<I", buf, pos)[0]
    pos += 4
    labels = []
    for _ in range(ndims):
        pos = aligned(pos, 4)
        n = struct.unpack_from("<I", buf, pos)[0]
        labels.append(buf[pos + 4:pos + 4 + n].rstrip(b"\x00").decode("utf-8", "replace"))
        pos += 4 + n
        pos = aligned(pos, 4)
        pos += 8  # size, stride
    pos = aligned(pos, 4)
    pos += 4  # data_offset
    count = struct.unpack_from("<I", buf, pos)[0]
    return tuple(labels), count, pos + 4


def _multiarray_values(topic, type_name, raw):
    """``(labels, (n, k) values)`` of serialized Float64/UInt8 multi-arrays."""
    width, align, dtype = ((8, 8, "<f8") if type_name.endswith("Float64MultiArray")
                           else (1, 1, "u1"))
    if not raw.shape[0]:
        return (), np.zeros((0, 0), dtype=dtype)
    labels, count, pos = _parse_multiarray_head(raw[0])
    counts = np.ascontiguousarray(raw[:, pos - 4:pos]).view("<u4").reshape(-1)
    if np.any(counts != count):
        raise BagError(f"read_arrays: messages on {topic!r} have different element counts")
    start = aligned(pos, align)
    data = np.ascontiguousarray(raw[:, start:start + width * count]).view(dtype)
    return labels, data.reshape(raw.shape[0], count)


def read_arrays(bag: BagPath, topic: str) -> TopicArrays:
    """Fast numeric read of one topic as :class:`TopicArrays` (log-time order).

    Supported types: :data:`ARRAY_TYPES`. Float64 gives ``(n,)`` values, Clock
    ``(n,)`` sim times in s, the multi-arrays ``(n, k)`` (every message must
    carry the same number of elements). Uses the MCAP indexes, so the bag must
    be complete (run ``recover`` first on a killed recording). Several topics:
    :func:`~.payloads.read_payloads` once, then :func:`arrays_of` for each.
    """
    return arrays_of(topic, read_payloads(bag, [topic])[topic])


def arrays_of(topic: str, payloads: Payloads) -> TopicArrays:
    """:class:`TopicArrays` of the messages ``payloads`` of ``topic`` (see :func:`read_arrays`)."""
    type_name, t = payloads.type_name, payloads.time_ns
    if type_name not in ARRAY_TYPES:
        raise BagError(f"read_arrays: topic {topic!r} has type {type_name}; supported: "
                       f"{', '.join(ARRAY_TYPES)} (use read_messages for other types)")
    if payloads.rows is None:
        lengths = {len(b) for b in payloads.blobs or ()}
        raise BagError(f"read_arrays: messages on {topic!r} have different sizes "
                       f"{sorted(lengths)}; "
                       "use read_messages for variable-length data")
    raw = payloads.rows if t.size else np.zeros((0, _FLOAT64.stop), dtype=np.uint8)
    if raw.shape[0] and not np.all(raw[:, 1] & _LITTLE_ENDIAN_FLAG):
        raise BagError(f"read_arrays: {topic!r} holds big-endian CDR, which is not supported")
    labels = ()
    if type_name == "std_msgs/msg/Float64":
        data = np.ascontiguousarray(raw[:, _FLOAT64]).view("<f8").reshape(-1)
    elif type_name == "rosgraph_msgs/msg/Clock":
        sec = np.ascontiguousarray(raw[:, _CLOCK_SEC]).view("<i4").reshape(-1)
        nsec = np.ascontiguousarray(raw[:, _CLOCK_NANOSEC]).view("<u4").reshape(-1)
        data = sec.astype(np.float64) + nsec.astype(np.float64) * 1e-9
    else:
        labels, data = _multiarray_values(topic, type_name, raw)
    return TopicArrays(t, data, labels)
