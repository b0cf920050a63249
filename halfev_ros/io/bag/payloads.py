# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The serialized messages of chosen topics, gathered through the MCAP message indexes.

:func:`read_payloads` makes one pass over the chunks: a chunk holding any of the
topics is read and decompressed once, however many topics are asked for, and the
messages of each topic are cut out of it with numpy fancy indexing (no Python work
per message when a topic's messages have equal sizes, as those of a halfev bag do).
The messages come in the order mcap's reader yields them (log time, then position in
the file), so a decoder over them gives what one over :func:`~.reader.read_raw` gives.
"""

import os
import struct
from collections.abc import Iterator
from typing import IO, Any, NamedTuple

import numpy as np

from halfev_ros.io.bag.base import MESSAGE_FIXED_SIZE, MESSAGE_HEAD_SIZE, BagError, BagPath
from halfev_ros.io.bag.reader import read_raw, read_summary

# Byte offsets inside records, after the 9-byte record head (opcode, length).
_RECORD_HEAD = 9
_INDEX_LENGTH_AT = _RECORD_HEAD + 2           # message index: channel id u16, then length
_INDEX_PAIRS_AT = _INDEX_LENGTH_AT + 4
_CHUNK_COMPRESSION_AT = _RECORD_HEAD + 8 + 8 + 8 + 4  # start, end, size, crc
_MESSAGE_LENGTH = slice(1, 9)                  # a message record's length field


class Payloads(NamedTuple):
    """The serialized (CDR) messages of one topic, in mcap's log-time read order.

    ``time_ns`` ``(n,)`` int64 log times; ``rows`` ``(n, size)`` uint8, one message per
    row, when all messages have the same size, else None and ``blobs`` holds them as
    bytes. ``complete``: the indexes list as many messages as the bag's statistics
    count for the topic (False also without statistics).
    """
    type_name: str
    time_ns: np.ndarray
    rows: np.ndarray | None
    blobs: list[bytes] | None
    complete: bool

    def messages(self) -> list[bytes]:
        """Every message as bytes (for a decoder taking one message at a time)."""
        if self.rows is None:
            return list(self.blobs or ())
        return [row.tobytes() for row in self.rows]


def timed_messages(bag: BagPath, topic: str, payloads: Payloads) -> Iterator[tuple[int, bytes]]:
    """``(log time ns, bytes)`` of every message of ``topic``, one at a time: from
    ``payloads`` when the indexes list them all, else read again by
    :func:`~.reader.read_raw` (which reads every record of the chunks)."""
    if payloads.complete:
        return zip(payloads.time_ns.tolist(), payloads.messages(), strict=True)
    return ((t_ns, data) for _, _, t_ns, data in read_raw(bag, [topic]))


def _read_at(f: IO[bytes], offset: int, size: int, what: str) -> bytes:
    f.seek(offset)
    data = f.read(size)
    if len(data) != size:
        raise BagError(f"{f.name}: {what} at byte {offset} is cut short; "
                       f"run: halfev-bag recover on the bag")
    return data


def _decompress(comp: str, data: bytes, size: int, path: str) -> bytes:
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


def _chunk_data(f: IO[bytes], ci: Any) -> np.ndarray:
    """The uncompressed records of the chunk that chunk index ``ci`` points to."""
    rec = _read_at(f, ci.chunk_start_offset, ci.chunk_length, "chunk")
    pos = _CHUNK_COMPRESSION_AT
    clen = struct.unpack_from("<I", rec, pos)[0]
    comp = rec[pos + 4:pos + 4 + clen].decode()
    pos += 4 + clen
    dlen = struct.unpack_from("<Q", rec, pos)[0]
    return np.frombuffer(_decompress(comp, rec[pos + 8:pos + 8 + dlen],
                                     ci.uncompressed_size, f.name), dtype=np.uint8)


def _index_pairs(f: IO[bytes], offset: int) -> np.ndarray:
    """``(m, 2)`` uint64 ``(log time, offset in the chunk)`` of the message index at ``offset``."""
    nbytes = struct.unpack("<I", _read_at(f, offset + _INDEX_LENGTH_AT, 4, "message index"))[0]
    return np.frombuffer(_read_at(f, offset + _INDEX_PAIRS_AT, nbytes, "message index"),
                         dtype="<u8").reshape(-1, 2)


def _rows_at(chunk: np.ndarray, starts: np.ndarray, width: int) -> np.ndarray:
    """``(m, width)`` copy of the bytes of ``chunk`` from each of ``starts``: rows of a
    window view, so no ``(m, width)`` index array is built (Odometry is 724 bytes)."""
    if width < 1 or width > chunk.size:
        return chunk[starts[:, None] + np.arange(width)]   # IndexError if out of the chunk
    windows = np.ndarray((chunk.size - width + 1, width), np.uint8, chunk, 0, (1, 1))
    return windows[starts]


class _Gathered:
    """What one topic's message indexes point to, chunk by chunk."""

    def __init__(self) -> None:
        self.times: list[np.ndarray] = []
        self.chunks: list[tuple[int, int]] = []   # (chunk start offset, its messages)
        self.offsets: list[np.ndarray] = []    # each message's offset inside its chunk
        self.blocks: list[np.ndarray] = []     # (m, size) rows, or (1, size) per message

    def add(self, chunk_start: int, pairs: np.ndarray, chunk: np.ndarray) -> None:
        offs = pairs[:, 1].astype(np.int64)
        rec_len = _rows_at(chunk, offs + _MESSAGE_LENGTH.start,
                           _MESSAGE_LENGTH.stop - _MESSAGE_LENGTH.start)
        size = rec_len.view("<u8").reshape(-1).astype(np.int64) - MESSAGE_FIXED_SIZE
        self.times.append(pairs[:, 0].astype(np.int64))
        self.chunks.append((chunk_start, offs.size))
        self.offsets.append(offs)
        if (size == size[0]).all():
            self.blocks.append(_rows_at(chunk, offs + MESSAGE_HEAD_SIZE, int(size[0])))
        else:
            self.blocks.extend(chunk[o + MESSAGE_HEAD_SIZE:o + MESSAGE_HEAD_SIZE + s][None, :]
                               for o, s in zip(offs, size, strict=False))

    def payloads(self, type_name: str, expected: int | None) -> Payloads:
        if not self.times:
            return Payloads(type_name, np.zeros(0, dtype=np.int64),
                            np.zeros((0, 0), dtype=np.uint8), None, expected == 0)
        t = np.concatenate(self.times)
        order = None
        if t.size > 1 and not np.all(np.diff(t) > 0):
            # mcap's reader: log time, then chunk position, then position in the chunk
            chunks = np.repeat(*np.array(self.chunks, dtype=np.int64).T)
            order = np.lexsort((np.concatenate(self.offsets), chunks, t))
            t = t[order]
        complete = expected == t.size
        if len({b.shape[1] for b in self.blocks}) == 1:
            rows = np.concatenate(self.blocks)
            return Payloads(type_name, t, rows if order is None else rows[order], None,
                            complete)
        blobs = [row.tobytes() for block in self.blocks for row in block]
        if order is not None:
            blobs = [blobs[i] for i in order]
        return Payloads(type_name, t, None, blobs, complete)


def read_payloads(bag: BagPath, topics: list[str]) -> dict[str, Payloads]:
    """``{topic: Payloads}`` of ``topics``, each chunk of the bag decompressed once.

    Uses the MCAP indexes, so the bag must be complete (run ``recover`` first on a
    killed recording); a topic the bag lacks is a :class:`BagError` naming its topics.
    """
    summary, f = read_summary(bag)
    with f:
        by_topic = {c.topic: c for c in summary.channels.values()}
        missing = [t for t in topics if t not in by_topic]
        if missing:
            raise BagError(f"topic {missing[0]!r} is not in bag {os.fspath(bag)!r}; topics: "
                           f"{', '.join(sorted(by_topic))}")
        cids = {t: by_topic[t].id for t in topics}
        gathered = {cid: _Gathered() for cid in cids.values()}
        for ci in summary.chunk_indexes:
            chunk = None
            for cid, part in gathered.items():
                off = ci.message_index_offsets.get(cid)
                if off is None:
                    continue
                pairs = _index_pairs(f, off)
                if not len(pairs):
                    continue
                if chunk is None:
                    chunk = _chunk_data(f, ci)
                part.add(ci.chunk_start_offset, pairs, chunk)
    stats = summary.statistics
    counts = dict(stats.channel_message_counts) if stats is not None else {}
    out = {}
    for topic, cid in cids.items():
        type_name = summary.schemas[summary.channels[cid].schema_id].name
        out[topic] = gathered[cid].payloads(type_name, counts.get(cid))
    return out
