# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Fast numeric reads: every message of one topic decoded at once with numpy.

The messages of a topic are gathered through the MCAP message indexes
(chunk by chunk, one fancy-indexing step per chunk) and their CDR payloads
decoded column-wise, which is orders of magnitude faster than decoding one
message object at a time for the 10 kHz topics.
"""

import os
import struct
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from halfev_ros.io.bag.base import MESSAGE_FIXED_SIZE, MESSAGE_HEAD_SIZE, BagError, BagPath
from halfev_ros.io.bag.reader import read_summary

ARRAY_TYPES = ("std_msgs/msg/Float64", "std_msgs/msg/Float64MultiArray",
               "std_msgs/msg/UInt8MultiArray", "rosgraph_msgs/msg/Clock")

# Byte offsets inside records, after the 9-byte record head (opcode, length).
_RECORD_HEAD = 9
_INDEX_LENGTH_AT = _RECORD_HEAD + 2           # message index: channel id u16, then length
_INDEX_PAIRS_AT = _INDEX_LENGTH_AT + 4
_CHUNK_COMPRESSION_AT = _RECORD_HEAD + 8 + 8 + 8 + 4  # start, end, size, crc
_MESSAGE_LENGTH = slice(1, 9)                  # a message record's length field
# CDR: 4-byte encapsulation header, then the body (alignment counts from its start).
_CDR_BODY = 4
_LITTLE_ENDIAN_FLAG = 1                        # low bit of the encapsulation's second byte
_FLOAT64 = slice(_CDR_BODY, _CDR_BODY + 8)
_CLOCK_SEC = slice(_CDR_BODY, _CDR_BODY + 4)
_CLOCK_NANOSEC = slice(_CDR_BODY + 4, _CDR_BODY + 8)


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


def _align(pos, n):
    """Padding after ``pos`` (offset in the serialized message) to an ``n``-byte boundary."""
    return (-(pos - _CDR_BODY)) % n


def _parse_multiarray_head(row):
    """(labels, data count, offset of first element) of a serialized multi-array."""
    if row[1] & _LITTLE_ENDIAN_FLAG == 0:
        raise BagError("big-endian CDR is not supported by read_arrays")
    buf = row.tobytes()
    pos = _CDR_BODY
    ndims = struct.unpack_from("<I", buf, pos)[0]
    pos += 4
    labels = []
    for _ in range(ndims):
        pos += _align(pos, 4)
        n = struct.unpack_from("<I", buf, pos)[0]
        labels.append(buf[pos + 4:pos + 4 + n].rstrip(b"\x00").decode("utf-8", "replace"))
        pos += 4 + n
        pos += _align(pos, 4)
        pos += 8  # size, stride
    pos += _align(pos, 4)
    pos += 4  # data_offset
    count = struct.unpack_from("<I", buf, pos)[0]
    return tuple(labels), count, pos + 4


def _read_at(f, offset, size, what):
    f.seek(offset)
    data = f.read(size)
    if len(data) != size:
        raise BagError(f"{f.name}: {what} at byte {offset} is cut short; "
                       f"run: halfev-bag recover on the bag")
    return data


def _decompress(comp, data, size, path):
    try:
        if comp == "zstd":
            import zstandard
            return zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
        if comp == "lz4":
            import lz4.frame
            return lz4.frame.decompress(data)
    except ImportError:
        raise BagError(f"reading {comp} chunks needs the "
                       f"{'zstandard' if comp == 'zstd' else 'lz4'} Python package") from None
    if comp:
        raise BagError(f"{path}: unsupported chunk compression {comp!r}")
    return data


def _chunk_data(f, ci):
    """The uncompressed records of the chunk that chunk index ``ci`` points to."""
    rec = _read_at(f, ci.chunk_start_offset, ci.chunk_length, "chunk")
    pos = _CHUNK_COMPRESSION_AT
    clen = struct.unpack_from("<I", rec, pos)[0]
    comp = rec[pos + 4:pos + 4 + clen].decode()
    pos += 4 + clen
    dlen = struct.unpack_from("<Q", rec, pos)[0]
    return np.frombuffer(_decompress(comp, rec[pos + 8:pos + 8 + dlen],
                                     ci.uncompressed_size, f.name), dtype=np.uint8)


def _payloads(bag, topic):
    """Type, log times and payload rows of one topic, gathered through the message indexes."""
    summary, f = read_summary(bag)
    with f:
        cids = [c.id for c in summary.channels.values() if c.topic == topic]
        if not cids:
            raise BagError(f"topic {topic!r} is not in bag {os.fspath(bag)!r}; topics: "
                           f"{', '.join(sorted(c.topic for c in summary.channels.values()))}")
        cid = cids[0]
        type_name = summary.schemas[summary.channels[cid].schema_id].name
        times, rows = [], []
        for ci in summary.chunk_indexes:
            off = ci.message_index_offsets.get(cid)
            if off is None:
                continue
            nbytes = struct.unpack("<I", _read_at(f, off + _INDEX_LENGTH_AT, 4,
                                                  "message index"))[0]
            pairs = np.frombuffer(_read_at(f, off + _INDEX_PAIRS_AT, nbytes, "message index"),
                                  dtype="<u8").reshape(-1, 2)
            if not len(pairs):
                continue
            chunk = _chunk_data(f, ci)
            offs = pairs[:, 1].astype(np.int64)
            rec_len = np.ascontiguousarray(
                chunk[offs[:, None] + np.arange(_MESSAGE_LENGTH.start, _MESSAGE_LENGTH.stop)])
            size = rec_len.view("<u8").reshape(-1).astype(np.int64) - MESSAGE_FIXED_SIZE
            times.append(pairs[:, 0].astype(np.int64))
            if np.all(size == size[0]):
                rows.append(chunk[offs[:, None] + MESSAGE_HEAD_SIZE + np.arange(size[0])])
            else:
                rows.extend(chunk[o + MESSAGE_HEAD_SIZE:o + MESSAGE_HEAD_SIZE + s][None, :]
                            for o, s in zip(offs, size, strict=False))
    t = np.concatenate(times) if times else np.zeros(0, dtype=np.int64)
    return type_name, t, rows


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
    start = pos + _align(pos, align)
    data = np.ascontiguousarray(raw[:, start:start + width * count]).view(dtype)
    return labels, data.reshape(raw.shape[0], count)


def read_arrays(bag: BagPath, topic: str) -> TopicArrays:
    """Fast numeric read of one topic as :class:`TopicArrays` (log-time order).

    Supported types: :data:`ARRAY_TYPES`. Float64 gives ``(n,)`` values, Clock
    ``(n,)`` sim times in s, the multi-arrays ``(n, k)`` (every message must
    carry the same number of elements). Uses the MCAP indexes, so the bag must
    be complete (run ``recover`` first on a killed recording).
    """
    type_name, t, rows = _payloads(bag, topic)
    if type_name not in ARRAY_TYPES:
        raise BagError(f"read_arrays: topic {topic!r} has type {type_name}; supported: "
                       f"{', '.join(ARRAY_TYPES)} (use read_messages for other types)")
    lengths = {r.shape[1] for r in rows}
    if len(lengths) > 1:
        raise BagError(f"read_arrays: messages on {topic!r} have different sizes "
                       f"{sorted(lengths)}; "
                       "use read_messages for variable-length data")
    raw = np.concatenate(rows) if rows else np.zeros((0, _FLOAT64.stop), dtype=np.uint8)
    if raw.shape[0] and not np.all(raw[:, 1] & _LITTLE_ENDIAN_FLAG):
        raise BagError(f"read_arrays: {topic!r} holds big-endian CDR, which is not supported")
    order = np.argsort(t, kind="stable") if np.any(np.diff(t) < 0) else None
    if order is not None:
        t, raw = t[order], raw[order]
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
