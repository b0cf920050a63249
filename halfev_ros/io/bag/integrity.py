# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Integrity of a complete MCAP file: summary, data-section and chunk CRCs, message indexes.

:func:`check` runs whenever a halfev tool opens a complete bag: one CRC pass over the
data section when the file has its CRC, else every chunk's CRC and message index; a
file that passed is remembered by identity (device, inode, size, mtime). Any damage
raises :class:`BagCorruptError` listing each bad part with its byte offset, log-time
range and topics. What each CRC covers and the costs: docs/bags.md, "Integrity".
"""

import os
import struct
import zlib
from collections.abc import Iterable
from typing import IO, NamedTuple

import numpy as np
from mcap.summary import Summary

from halfev_ros.io.bag.base import MAGIC, BagError

_RECORD_HEAD = struct.Struct("<BQ")                  # opcode, record length
_FOOTER = struct.Struct("<BQQQI")                    # head, summary start, offsets start, crc
_FOOTER_CRC_AT = _FOOTER.size - 4                    # the footer's CRC covers what precedes it
_DATA_END = struct.Struct("<BQI")                    # head, data section crc
_CHUNK_FIXED = struct.Struct("<BQQQQI")              # head, start, end, size, crc
_OP_FOOTER, _OP_DATA_END, _OP_CHUNK, _OP_MESSAGE_INDEX, _OP_MESSAGE = 0x02, 0x0F, 0x06, \
    0x07, 0x05
_MESSAGE_INDEX_FIXED = struct.Struct("<BQHI")        # head, channel id, pairs byte length
# Message record inside a chunk: opcode u8, length u64, channel u16, sequence u32, log u64.
_MSG_CHANNEL_AT, _MSG_LOG_AT = 9, 15
_CRC_BLOCK = 16 << 20                                # bytes per crc32 call
NS_PER_S = 1e9

_VERIFIED: dict[str, tuple[int, int, int, int]] = {}   # real path -> identity that passed


class Damage(NamedTuple):
    """One damaged part of an MCAP file."""
    offset: int      # byte offset of the damaged record (or region) in the file
    length: int      # its length, bytes
    start_ns: int    # log-time range of the messages it holds (0, 0 if unknown)
    end_ns: int
    topics: tuple    # topics with messages in it (() if unknown)
    reason: str

    def describe(self) -> str:
        where = f"bytes {self.offset}-{self.offset + self.length}"
        if self.topics or self.end_ns:
            where += (f", log time {self.start_ns / NS_PER_S:.6f}-{self.end_ns / NS_PER_S:.6f} s"
                      f", topics {', '.join(self.topics) or 'none'}")
        return f"{where}: {self.reason}"


class BagCorruptError(BagError):
    """A complete bag whose CRCs or indexes do not match: ``damage`` lists the bad parts."""

    def __init__(self, path: str | os.PathLike[str], damage: Iterable[Damage],
                 bag: str | os.PathLike[str] | None = None) -> None:
        self.path = path
        self.damage = list(damage)
        head = f"{path}: corrupt, {len(self.damage)} damaged part(s): "
        fix = f"; run: halfev-bag recover {bag or path} (keeps the good chunks)"
        super().__init__(head + "; ".join(d.describe() for d in self.damage) + fix)


def _crc_range(f, start, end):
    """zlib CRC-32 of the file bytes ``[start, end)``."""
    f.seek(start)
    crc = 0
    left = end - start
    while left > 0:
        block = f.read(min(left, _CRC_BLOCK))
        if not block:
            break
        crc = zlib.crc32(block, crc)
        left -= len(block)
    return crc


def _footer(f, size):
    """``(footer offset, summary start, summary CRC)``, or ``None`` if there is no footer."""
    at = size - len(MAGIC) - _FOOTER.size
    if at < len(MAGIC):
        return None
    f.seek(at)
    op, length, summary_start, _, crc = _FOOTER.unpack(f.read(_FOOTER.size))
    if op != _OP_FOOTER or length != _FOOTER.size - _RECORD_HEAD.size:
        return None
    return at, summary_start, crc


_SUMMARY_DAMAGE = "summary section CRC mismatch (chunk indexes, statistics)"
_FOOTER_DAMAGE = "footer damaged"


def summary_is_sound(damage: list[Damage] | None) -> bool:
    """Whether the summary (chunk indexes) can locate the chunks despite ``damage``."""
    return damage is not None and not any(
        d.reason in (_SUMMARY_DAMAGE, _FOOTER_DAMAGE) for d in damage)


def _summary_damage(f, footer):
    at, summary_start, crc = footer
    start = summary_start or at
    if crc and _crc_range(f, start, at + _FOOTER_CRC_AT) != crc:
        return [Damage(start, at + _FOOTER.size - start, 0, 0, (), _SUMMARY_DAMAGE)]
    return []


def _data_section_crc(f, footer):
    """``(DataEnd offset, stored CRC)``; CRC 0 when absent or DataEnd is not where expected."""
    at, summary_start, _ = footer
    end = (summary_start or at) - _DATA_END.size
    if end < len(MAGIC):
        return 0, 0
    f.seek(end)
    op, length, crc = _DATA_END.unpack(f.read(_DATA_END.size))
    if op != _OP_DATA_END or length != _DATA_END.size - _RECORD_HEAD.size:
        return 0, 0
    return end, crc


def _decompress(comp, data, size):
    if comp == "zstd":
        import zstandard
        return zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
    if comp == "lz4":
        import lz4.frame
        return lz4.frame.decompress(data)
    if comp:
        raise ValueError(f"unsupported compression {comp!r}")
    return data


def chunk_records(rec: bytes, uncompressed_size: int) -> bytes:
    """Uncompressed records of a chunk record ``rec`` (bytes, from its opcode on).

    :raises ValueError: with the reason when the chunk is damaged.
    """
    if len(rec) < _CHUNK_FIXED.size + 4:
        raise ValueError("chunk record cut short")
    op, length, _, _, size, crc = _CHUNK_FIXED.unpack_from(rec)
    if op != _OP_CHUNK or length != len(rec) - _RECORD_HEAD.size:
        raise ValueError("chunk record head damaged")
    pos = _CHUNK_FIXED.size
    clen = struct.unpack_from("<I", rec, pos)[0]
    comp = bytes(rec[pos + 4:pos + 4 + clen]).decode("ascii", "replace")
    pos += 4 + clen
    if pos + 8 > len(rec):
        raise ValueError("chunk record head damaged")
    dlen = struct.unpack_from("<Q", rec, pos)[0]
    if size != uncompressed_size or pos + 8 + dlen != len(rec):
        raise ValueError("chunk sizes do not match the chunk index")
    try:
        data = _decompress(comp, bytes(rec[pos + 8:pos + 8 + dlen]), size)
    except ValueError:
        raise
    except Exception as exc:  # noqa: BLE001 - every decompressor has its own error types
        raise ValueError(f"cannot be decompressed ({type(exc).__name__}: {exc})") from None
    if len(data) != size:
        raise ValueError(f"decompresses to {len(data)} bytes, the chunk says {size}")
    if crc and zlib.crc32(data) != crc:
        raise ValueError(f"chunk CRC mismatch (stored {crc:#010x}, "
                         f"computed {zlib.crc32(data):#010x})")
    return data


def _index_damage(f, ci, data):
    """Reason why the message indexes of a chunk do not match its records, or ``""``."""
    chunk = np.frombuffer(data, dtype=np.uint8)
    for cid, off in ci.message_index_offsets.items():
        f.seek(off)
        head = f.read(_MESSAGE_INDEX_FIXED.size)
        if len(head) != _MESSAGE_INDEX_FIXED.size:
            return f"message index of channel {cid} cut short"
        op, length, rec_cid, nbytes = _MESSAGE_INDEX_FIXED.unpack(head)
        if op != _OP_MESSAGE_INDEX or rec_cid != cid or nbytes % 16 or \
                length != nbytes + _MESSAGE_INDEX_FIXED.size - _RECORD_HEAD.size:
            return f"message index of channel {cid} damaged (head)"
        pairs = np.frombuffer(f.read(nbytes), dtype="<u8")
        if pairs.size * 8 != nbytes:
            return f"message index of channel {cid} cut short"
        pairs = pairs.reshape(-1, 2)
        offs = pairs[:, 1]
        if np.any(offs > max(0, len(data) - _MSG_LOG_AT - 8)):
            return f"message index of channel {cid} points outside the chunk"
        offs = offs.astype(np.int64)
        channel = chunk[offs + _MSG_CHANNEL_AT].astype(np.uint16) \
            | (chunk[offs + _MSG_CHANNEL_AT + 1].astype(np.uint16) << 8)
        log = chunk[offs[:, None] + np.arange(_MSG_LOG_AT, _MSG_LOG_AT + 8)].view("<u8")[:, 0]
        if not (np.all(chunk[offs] == _OP_MESSAGE) and np.all(channel == cid)
                and np.array_equal(log, pairs[:, 0])):
            return f"message index of channel {cid} does not match the chunk's messages"
    return ""


def _chunk_damage(f, summary, indexes=True):
    """Damage of every chunk (decompressed, CRC and optionally message indexes checked)."""
    names = {c.id: c.topic for c in summary.channels.values()}
    out = []
    for ci in summary.chunk_indexes:
        f.seek(ci.chunk_start_offset)
        rec = f.read(ci.chunk_length)
        try:
            data = chunk_records(rec, ci.uncompressed_size)
            reason = _index_damage(f, ci, data) if indexes else ""
        except ValueError as exc:
            reason = str(exc)
        if reason:
            topics = tuple(sorted(names.get(c, f"channel {c}") for c in ci.message_index_offsets))
            out.append(Damage(ci.chunk_start_offset, ci.chunk_length, ci.message_start_time,
                              ci.message_end_time, topics, reason))
    return out


def find_damage(f: IO[bytes], summary: Summary) -> list[Damage]:
    """Every :class:`Damage` of the open complete MCAP file ``f`` (``[]`` if sound)."""
    size = os.fstat(f.fileno()).st_size
    footer = _footer(f, size)
    if footer is None:
        return [Damage(max(0, size - 64), min(size, 64), 0, 0, (), _FOOTER_DAMAGE)]
    damage = _summary_damage(f, footer)
    if damage:
        return damage  # the chunk indexes cannot be trusted to locate anything
    end, crc = _data_section_crc(f, footer)
    if crc and _crc_range(f, 0, end) == crc:
        return []
    damage = _chunk_damage(f, summary)
    if crc and not damage:
        damage = [Damage(0, end, 0, 0, (), "data section CRC mismatch outside the chunks "
                         "(header, schema, channel or metadata records)")]
    return damage


def check(path: str | os.PathLike[str], summary: Summary, f: IO[bytes],
          bag: str | os.PathLike[str] | None = None) -> None:
    """Raise :class:`BagCorruptError` if the open complete file ``f`` at ``path`` is damaged."""
    st = os.fstat(f.fileno())
    key = os.path.realpath(path)
    ident = (st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns)
    if _VERIFIED.get(key) == ident:
        return
    damage = find_damage(f, summary)
    if damage:
        raise BagCorruptError(path, damage, bag)
    _VERIFIED[key] = ident
