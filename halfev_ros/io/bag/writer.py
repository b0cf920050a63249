# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Writing bags: one rosbag2 MCAP file through ``mcap.writer.Writer``, plus metadata.yaml.

mcap's Writer lays out the file; added here: chunks closed by size, by log-time span
and by wall time (``chunk_interval``: what a SIGKILL can lose at most), and a fast path
that packs message records straight into the open chunk (:class:`McapWriter`).
Compression is mcap's (zstd, lz4, none); all times are integer nanoseconds. Details:
docs/bags.md, "The writer"; timings: docs/performance.md, "Bag writing".
"""

import contextlib
import errno
import functools
import importlib.util
import os
import struct
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import mcap.writer as mcap
import numpy as np
import numpy.typing as npt
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.writer import CompressionType, Writer

from halfev_ros.io.bag.base import (
    COMPRESSIONS,
    DEFAULT_CHUNK_INTERVAL,
    DEFAULT_CHUNK_SIZE,
    LIBRARY,
    MESSAGE_FIXED_SIZE,
    PROFILE,
    BagError,
    BagPath,
    BagStorageError,
)
from halfev_ros.io.bag.metadata import (
    DEFAULT_QOS,
    MCAP_METADATA_NAME,
    Topic,
    metadata_dict,
    qos_yaml,
    write_metadata,
)
from halfev_ros.io.bag.msgdefs import message_definition, type_description_hash

# Message record head: opcode, length, channel, sequence, log time, publish time.
_MSG_HEAD = struct.Struct("<BQHIQQ")
_OP_MESSAGE = int(Opcode.MESSAGE)
_SEQUENCE_MASK = 0xFFFFFFFF
_WRITER_PRIVATE = ("_Writer__chunk_builder", "_Writer__statistics")

_COMPRESSION = {"zstd": (CompressionType.ZSTD, "zstandard"),
                "lz4": (CompressionType.LZ4, "lz4"),
                "none": (CompressionType.NONE, None)}


def compression_type(compression: str | None) -> CompressionType:
    """mcap's :class:`CompressionType` for ``"zstd"``, ``"lz4"`` or ``"none"``."""
    key = "none" if compression in ("", None) else compression
    if key not in _COMPRESSION:
        raise BagError(f"unknown compression {compression!r}; "
                       f"expected one of {', '.join(COMPRESSIONS)}")
    ctype, module = _COMPRESSION[key]
    if module is not None and importlib.util.find_spec(module) is None:
        raise BagError(f"compression {key!r} needs the {module!r} Python package")
    return ctype


class _MessageIndex:
    """Message index of one channel in the open chunk: log times and record offsets."""

    __slots__ = ("channel_id", "times", "offsets")

    def __init__(self, channel_id: int) -> None:
        self.channel_id = channel_id
        self.times: list[int] = []
        self.offsets: list[int] = []

    def write(self, stream):
        """The MESSAGE_INDEX record, as ``mcap.records.MessageIndex.write`` but in one array."""
        pairs = np.empty((len(self.times), 2), dtype="<u8")
        pairs[:, 0] = self.times
        pairs[:, 1] = self.offsets
        body = pairs.tobytes()
        stream.start_record(Opcode.MESSAGE_INDEX)
        stream.write2(self.channel_id)
        stream.write4(len(body))
        stream.write(body)
        stream.finish_record()


class _Chunk:
    """The open chunk, with the interface mcap 1.6's Writer uses of its ChunkBuilder."""

    def __init__(self):
        self.reset()

    def reset(self) -> None:
        self.buf = bytearray()
        self.message_indices: dict[int, _MessageIndex] = {}   # channel id -> _MessageIndex
        self.message_start_time = 0
        self.message_end_time = 0
        # time.monotonic() of the first message, None if empty
        self.wall_start: float | None = None

    @property
    def count(self):
        return len(self.buf)

    @property
    def num_messages(self):
        return sum(len(i.times) for i in self.message_indices.values())

    def end(self):
        return bytes(self.buf)

    def _add_record(self, record):
        builder = RecordBuilder()
        record.write(builder)
        self.buf += builder.end()

    add_schema = _add_record
    add_channel = _add_record

    def index(self, channel_id):
        idx = self.message_indices.get(channel_id)
        if idx is None:
            idx = self.message_indices[channel_id] = _MessageIndex(channel_id)
        return idx


@functools.lru_cache(maxsize=64)
def _batch_dtype(size):
    """Record layout of a batch of messages of ``size`` payload bytes (built once per size)."""
    return np.dtype([("op", "u1"), ("len", "<u8"), ("ch", "<u2"), ("seq", "<u4"),
                     ("log", "<u8"), ("pub", "<u8"), ("data", "u1", (size,))])


class McapWriter:
    """One MCAP file (``ros2`` profile) with time-bounded chunks; see the module docstring.

    A file-system error while writing (full disk ...) does not raise from the
    per-message :meth:`write`, which runs in subscription callbacks: it is kept in
    :attr:`error` (a :class:`BagStorageError`), later chunks are dropped, and
    :meth:`close` raises it. The file then ends with the last chunk the OS took.
    """

    def __init__(self, path: str, compression: str | None = "zstd",
                 chunk_size: int = DEFAULT_CHUNK_SIZE,
                 chunk_interval: float = DEFAULT_CHUNK_INTERVAL) -> None:
        self.path = path
        self.chunk_size = int(chunk_size)
        self._span_ns = int(chunk_interval * 1e9)
        self._wall_span = float(chunk_interval)
        self.error: BagStorageError | None = None   # once the file system refused a write
        self._lost: dict[int, int] = {}   # channel id -> messages counted but not in the file
        ctype = compression_type(compression)
        try:
            self._file = open(path, "wb")  # noqa: SIM115 - closed by its owner
        except OSError as exc:
            raise BagStorageError(path, exc, "create") from None
        # The data-section CRC lets readers check the whole file in one pass.
        self._writer: Writer | None = Writer(self._file, chunk_size=self.chunk_size,
                                             compression=ctype, enable_data_crcs=True)
        # mcap 1.6 keeps its chunk builder and statistics private; the fast path
        # fills the chunk and the counts are handed over at close.
        writer = self._writer
        if not all(hasattr(writer, a) for a in _WRITER_PRIVATE):
            writer.finish()
            raise BagError(f"mcap {mcap.__version__}: its Writer lacks {_WRITER_PRIVATE}; "
                           "install the mcap version of requirements.txt")
        # checked above: mcap's private chunk builder, replaced by the fast path's
        self._chunk = writer._Writer__chunk_builder = _Chunk()  # type: ignore[attr-defined]
        self._schema_ids: dict[tuple[str, str, bytes], int] = {}   # (name, encoding, data) -> id
        self._seq: dict[int, int] = {}      # channel id -> next sequence number
        self.counts: dict[int, int] = {}    # channel id -> messages written
        self.message_count = 0
        self.start_time: int | None = None
        self.end_time: int | None = None
        writer.start(PROFILE, LIBRARY)
        self._flush()
        if self.error is not None:
            self._abandon()
            raise self.error

    def _flush(self):
        """Close the open chunk into the file; a file-system error is kept, not raised."""
        if self.error is not None:
            self._drop_chunk()
            return
        assert self._writer is not None   # abandoned only with an error, returned above
        try:
            self._writer.flush()
        except OSError as exc:
            self.error = BagStorageError(self.path, exc)
            self._drop_chunk()

    def _drop_chunk(self):
        for cid, idx in self._chunk.message_indices.items():
            self._lost[cid] = self._lost.get(cid, 0) + len(idx.times)
        self._chunk.reset()

    def _abandon(self):
        """Close the file after a storage error (what the OS took stays on disk)."""
        self._writer = None
        with contextlib.suppress(OSError):  # the buffered tail cannot be written either
            self._file.close()

    def written_counts(self) -> dict[int, int]:
        """Messages per channel id handed to the file (all counted ones unless it failed)."""
        return {c: n - self._lost.get(c, 0) for c, n in self.counts.items()}

    def add_schema(self, name: str, encoding: str, data: bytes) -> int:
        key = (name, encoding, data)
        if key not in self._schema_ids:
            assert self._writer is not None, "schema added after close"
            self._schema_ids[key] = self._writer.register_schema(name, encoding, data)
        return self._schema_ids[key]

    def add_channel(self, topic: str, schema_id: int, message_encoding: str = "cdr",
                    metadata: Mapping[str, str] | None = None) -> int:
        assert self._writer is not None, "channel added after close"
        cid = self._writer.register_channel(topic, message_encoding, schema_id,
                                            dict(metadata or {}))
        self._seq[cid] = 0
        self.counts[cid] = 0
        return cid

    def add_metadata(self, name: str, mapping: Mapping[str, str]) -> None:
        """A metadata record, between chunks and handed to the OS at once (after a storage
        error: not written, the error is kept)."""
        self._flush()
        if self.error is not None:
            return
        assert self._writer is not None, "metadata added after close"
        try:
            self._writer.add_metadata(name, dict(mapping))
        except OSError as exc:
            self.error = BagStorageError(self.path, exc)
            return
        self._flush()

    def write(self, cid: int, log_time: int, data: bytes,
              publish_time: int | None = None) -> None:
        """Append one message; close the chunk if it is full or old enough."""
        seq = self._seq[cid]
        self._seq[cid] = seq + 1
        chunk = self._chunk
        buf = chunk.buf
        idx = chunk.message_indices.get(cid) or chunk.index(cid)
        idx.times.append(log_time)
        idx.offsets.append(len(buf))
        buf += _MSG_HEAD.pack(_OP_MESSAGE, MESSAGE_FIXED_SIZE + len(data), cid,
                              seq & _SEQUENCE_MASK, log_time,
                              log_time if publish_time is None else publish_time)
        buf += data
        self.counts[cid] += 1
        self.message_count += 1
        # Inline time bookkeeping: this is the recorder's per-message hot path.
        if chunk.wall_start is None:
            chunk.message_start_time = chunk.message_end_time = log_time
            chunk.wall_start = time.monotonic()
            if self.start_time is None:
                self.start_time = self.end_time = log_time
        elif log_time < chunk.message_start_time:
            chunk.message_start_time = log_time
        elif log_time > chunk.message_end_time:
            chunk.message_end_time = log_time
        # both set with the first message above (no narrowing check on the hot path)
        if log_time < self.start_time:  # type: ignore[operator]
            self.start_time = log_time
        elif log_time > self.end_time:  # type: ignore[operator]
            self.end_time = log_time
        if (len(buf) >= self.chunk_size or log_time - chunk.message_start_time >= self._span_ns
                or time.monotonic() - chunk.wall_start >= self._wall_span):
            self._flush()

    def _note_times(self, lo, hi):
        chunk = self._chunk
        chunk.message_start_time = min(chunk.message_start_time, lo)
        chunk.message_end_time = max(chunk.message_end_time, hi)
        self.start_time = lo if self.start_time is None else min(self.start_time, lo)
        self.end_time = hi if self.end_time is None else max(self.end_time, hi)

    def _batch_records(self, cid, times, payloads, dtype):
        recs = np.empty(len(times), dtype=dtype)
        recs["op"] = _OP_MESSAGE
        recs["len"] = MESSAGE_FIXED_SIZE + payloads.shape[1]
        recs["ch"] = cid
        seq0 = self._seq[cid]
        recs["seq"] = np.arange(seq0, seq0 + len(times), dtype=np.uint64) & _SEQUENCE_MASK
        recs["log"] = times
        recs["pub"] = times
        recs["data"] = payloads
        self._seq[cid] = seq0 + len(times)
        return recs.tobytes()

    def write_batch(self, cid: int, log_times: npt.ArrayLike, payloads: npt.ArrayLike,
                    wall_start: float | None = None) -> None:
        """Append many messages of one channel: ``payloads`` is an ``(n, size)`` uint8 array;
        ``wall_start``: the monotonic time [s] the first of them arrived, for the open chunk's
        age when they are older than what it holds (now when None)."""
        log_times = np.ascontiguousarray(log_times, dtype=np.uint64).reshape(-1)
        payloads = np.ascontiguousarray(payloads, dtype=np.uint8)
        n = log_times.shape[0]
        if payloads.ndim != 2 or payloads.shape[0] != n:
            raise BagError(f"write_batch: payloads must be ({n}, size) uint8, "
                           f"got {payloads.shape}")
        dtype = _batch_dtype(payloads.shape[1])
        rec_size = dtype.itemsize
        done = 0
        while done < n:
            chunk = self._chunk
            if chunk.wall_start is None:
                chunk.message_start_time = chunk.message_end_time = int(log_times[done])
                chunk.wall_start = time.monotonic() if wall_start is None else wall_start
            elif wall_start is not None and wall_start < chunk.wall_start:
                chunk.wall_start = wall_start   # its age counts from its oldest arrival
            room = max(1, (self.chunk_size - len(chunk.buf)) // rec_size)
            # Messages still inside the chunk's log-time span.
            limit = chunk.message_start_time + self._span_ns
            in_span = int(np.searchsorted(log_times[done:], limit, side="left"))
            k = max(1, min(n - done, room, in_span))
            t = log_times[done:done + k]
            base = len(chunk.buf)
            chunk.buf += self._batch_records(cid, t, payloads[done:done + k], dtype)
            idx = chunk.index(cid)
            idx.times.extend(t.tolist())
            idx.offsets.extend(range(base, base + rec_size * k, rec_size))
            self.counts[cid] += k
            self.message_count += k
            self._note_times(int(t.min()), int(t.max()))
            done += k
            if (len(chunk.buf) + rec_size > self.chunk_size
                    or int(t[-1]) + 1 - chunk.message_start_time >= self._span_ns
                    or time.monotonic() - chunk.wall_start >= self._wall_span):
                self._flush()
                if self.error is not None:
                    raise self.error

    def flush_if_due(self) -> None:
        """Close the open chunk if it has been open longer than the chunk interval (wall time)."""
        wall = self._chunk.wall_start
        if wall is not None and time.monotonic() - wall >= self._wall_span:
            self._flush()

    def close(self) -> None:
        """Last chunk, summary (statistics with the fast path's counts), footer.

        :raises BagStorageError: if any write failed (then the file has no summary).
        """
        if self._writer is None:
            if self.error is not None:
                raise self.error
            return
        if self.error is None:
            stats = self._writer._Writer__statistics  # type: ignore[attr-defined]  # private, checked at start
            stats.message_count = self.message_count
            stats.channel_message_counts.update(self.counts)
            stats.message_start_time = self.start_time or 0
            stats.message_end_time = self.end_time or 0
            try:
                self._writer.finish()
                self._file.close()
                self._writer = None
            except OSError as exc:
                self.error = BagStorageError(self.path, exc)
        if self.error is not None:
            self._abandon()
            raise self.error


class BagWriter:
    """Write a rosbag2 bag directory with one MCAP file.

    :param path_dir: bag directory to create; it must not exist or be empty.
    :param compression: MCAP chunk compression, ``"zstd"``, ``"lz4"`` or ``"none"``.
    :param chunk_size: close a chunk once it holds this many bytes (uncompressed).
    :param chunk_interval: also close a chunk once it spans this much log time or
        has been open this long in wall time, s. Bounds what a SIGKILL can lose.
    :param metadata: ``custom_data`` map for ``metadata.yaml`` (string values),
        e.g. ``SCENARIO_NAME_KEY`` and ``SCENARIO_TEXT_KEY``.
    :param metadata_per_topic: rewrite ``metadata.yaml`` after each new topic (what a
        recording that may be killed needs); False: at open and close only.

    Use :meth:`add_topic` then :meth:`write` (or :meth:`write_batch`), and
    :meth:`close` (or a ``with`` block).
    """

    def __init__(self, path_dir: BagPath, compression: str | None = "zstd",
                 chunk_size: int = DEFAULT_CHUNK_SIZE,
                 chunk_interval: float = DEFAULT_CHUNK_INTERVAL,
                 metadata: Mapping[str, object] | None = None, *,
                 metadata_per_topic: bool = True) -> None:
        path_dir = os.path.abspath(os.fspath(path_dir))
        if os.path.exists(path_dir) and not os.path.isdir(path_dir):
            raise BagStorageError(path_dir, FileExistsError(
                errno.EEXIST, "exists and is a file, not a directory; choose a new path"),
                "create the bag directory")
        if os.path.isdir(path_dir) and os.listdir(path_dir):
            raise BagError(f"bag output {path_dir!r} already exists and is not an empty "
                           "directory; choose a new path")
        if chunk_size <= 0 or chunk_interval <= 0:
            raise BagError(f"chunk_size ({chunk_size}) and chunk_interval ({chunk_interval}) "
                           "must be positive")
        compression_type(compression)  # fail before creating anything
        try:
            os.makedirs(path_dir, exist_ok=True)
        except OSError as exc:
            raise BagStorageError(path_dir, exc, "create the bag directory") from None
        self.path = path_dir
        self.file_name = os.path.basename(path_dir.rstrip(os.sep)) + "_0.mcap"
        self.custom_data = {str(k): str(v) for k, v in (metadata or {}).items()}
        self._topics: dict[str, Topic] = {}   # name -> Topic
        self._cids: dict[str, int] = {}       # name -> channel id
        self._names: dict[int, str] = {}      # channel id -> name
        self._closed = False
        self._metadata_per_topic = metadata_per_topic
        self._mcap = McapWriter(os.path.join(path_dir, self.file_name), compression,
                                chunk_size, chunk_interval)
        if self.custom_data:
            self._mcap.add_metadata(MCAP_METADATA_NAME, self.custom_data)
        self._write_metadata()
        if self.error is not None:
            self._mcap._abandon()
            raise self.error

    def __enter__(self) -> "BagWriter":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def topics(self) -> list[str]:
        """Names of the topics added so far."""
        return list(self._topics)

    @property
    def error(self) -> BagStorageError | None:
        """The :class:`BagStorageError` that stopped the recording, or ``None``."""
        return self._mcap.error

    def add_topic(self, name: str, type_name: str,
                  qos: Sequence[Mapping[str, Any]] | None = None,
                  definition: str | None = None) -> int:
        """Declare a topic; returns its channel id (also accepted by :meth:`write`).

        :param name: absolute topic name, e.g. ``/ev/hall``.
        :param type_name: ``pkg/msg/Name``.
        :param qos: offered QoS profiles: a list of rosbag2 QoS dicts (see
            ``qos_profile``); default reliable KEEP_ALL.
        :param definition: full ``ros2msg`` text; looked up from the ``.msg`` files if omitted.
        """
        if name in self._topics:
            raise BagError(f"topic {name!r} added twice to bag {self.path!r}")
        qos = tuple(DEFAULT_QOS if qos is None else qos)
        text = message_definition(type_name) if definition is None else definition
        type_hash = type_description_hash(type_name)
        sid = self._mcap.add_schema(type_name, "ros2msg", text.encode("utf-8"))
        meta = {"offered_qos_profiles": qos_yaml(qos)}
        if type_hash:
            meta["topic_type_hash"] = type_hash
        cid = self._mcap.add_channel(name, sid, "cdr", meta)
        self._topics[name] = Topic(name, type_name, qos, type_hash)
        self._cids[name] = cid
        self._names[cid] = name
        if self._metadata_per_topic:
            self._write_metadata()
        return cid

    def _cid(self, topic):
        try:
            return topic if isinstance(topic, int) else self._cids[topic]
        except KeyError:
            raise BagError(f"topic {topic!r} was not added to bag {self.path!r}; "
                           "call add_topic first") from None

    def write(self, topic: str | int, log_time_ns: int, cdr_bytes: bytes,
              publish_time_ns: int | None = None) -> None:
        """Write one serialized message (``bytes``) at ``log_time_ns`` (int ns)."""
        self._mcap.write(self._cid(topic), int(log_time_ns), cdr_bytes, publish_time_ns)

    def write_batch(self, topic: str | int, log_times_ns: npt.ArrayLike,
                    payloads: npt.ArrayLike) -> None:
        """Write many messages of one topic at once.

        :param log_times_ns: ``(n,)`` int ns, non-decreasing.
        :param payloads: ``(n, size)`` uint8 array from :mod:`halfev_ros.io.cdr`.
        """
        self._mcap.write_batch(self._cid(topic), log_times_ns, payloads)

    def flush_if_due(self) -> None:
        """Close the open chunk if it is older than ``chunk_interval`` (call when idle)."""
        self._mcap.flush_if_due()

    def fast_writer(self) -> Callable[..., None]:
        """The unchecked per-message write ``f(channel_id, log_time_ns: int, data: bytes)``
        for hot loops; ``channel_id`` is what :meth:`add_topic` returned."""
        return self._mcap.write

    def fast_batch_writer(self) -> Callable[..., None]:
        """The unchecked batch write ``f(channel_id, log_times_ns, payloads, wall_start)``
        of :meth:`write_batch` (``wall_start``: see :meth:`McapWriter.write_batch`)."""
        return self._mcap.write_batch

    def counts(self) -> dict[str, int]:
        """Messages written so far, per topic name (without those a storage error lost)."""
        return {self._names[c]: n for c, n in self._mcap.written_counts().items()}

    def _write_metadata(self):
        """metadata.yaml now; a storage error is kept like one of the MCAP file."""
        m = self._mcap
        if m.error is not None:
            return  # keep the last metadata.yaml that was written
        try:
            write_metadata(self.path, metadata_dict(
                self.file_name, list(self._topics.values()), self.counts(), m.start_time,
                m.end_time, self.custom_data))
        except OSError as exc:
            m.error = BagStorageError(os.path.join(self.path, "metadata.yaml"), exc)

    def add_metadata(self, name: str, mapping: Mapping[str, str]) -> None:
        """An MCAP metadata record ``name`` (string keys and values), written at once."""
        if self._closed:
            raise ValueError(f"{self.path}: metadata {name!r} added after the bag was closed")
        self._mcap.add_metadata(name, {str(k): str(v) for k, v in mapping.items()})

    def close(self) -> None:
        """Finish the MCAP file (summary, indexes, footer) and write the final metadata.yaml.

        :raises BagStorageError: if the file system refused a write at any time.
        """
        if self._closed:
            return
        self._closed = True
        try:
            self._mcap.close()
        finally:
            self._write_metadata()  # skipped after a storage error
        if self._mcap.error is not None:
            raise self._mcap.error
