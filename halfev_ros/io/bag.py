"""rosbag2-compatible MCAP bags: writing, reading, inspection and crash recovery.

A bag is a directory holding ``metadata.yaml`` (rosbag2 format version 9) and
one MCAP file ``<dir name>_0.mcap`` with the ``ros2`` profile: schemas in
``ros2msg`` encoding carrying the full concatenated message definition, CDR
messages, channel metadata ``offered_qos_profiles`` and ``topic_type_hash``,
exactly as ``ros2 bag record -s mcap`` writes them, so ``ros2 bag``, Foxglove,
``rosbags`` and ``mcap_ros2`` all read these bags.

This module imports no ROS middleware: the offline runner writes bags with it
and analysis machines read bags with it (numpy, PyYAML, ``mcap`` and
``mcap_ros2`` only; the writer needs the ``.msg`` files of the recorded types,
found under ``<prefix>/share/<pkg>/msg``).

Crash safety: MCAP keeps the open chunk in memory, so a killed writer loses it.
:class:`BagWriter` closes a chunk when it holds ``chunk_size`` bytes, spans
``chunk_interval`` seconds of log time, or has been open ``chunk_interval``
seconds of wall time, and flushes the file after each chunk; a SIGKILL then
loses at most about ``chunk_interval`` of the log. :func:`recover` turns what
is left into a complete bag.

All times are integer nanoseconds (log time = sim time for halfev bags).
"""

import csv
import importlib.util
import os
import re
import struct
import sys
import time
import zlib
from typing import NamedTuple

import numpy as np
import yaml

try:
    import zstandard as _zstd
except ImportError:  # pragma: no cover - depends on the machine
    _zstd = None
try:
    import lz4.frame as _lz4
except ImportError:  # pragma: no cover - depends on the machine
    _lz4 = None

from halfev_ros.errors import UserError
from halfev_ros import __version__

MAGIC = b"\x89MCAP0\r\n"
PROFILE = "ros2"
LIBRARY = f"halfev_ros/{__version__}"

# MCAP opcodes.
OP_HEADER = 0x01
OP_FOOTER = 0x02
OP_SCHEMA = 0x03
OP_CHANNEL = 0x04
OP_MESSAGE = 0x05
OP_CHUNK = 0x06
OP_MESSAGE_INDEX = 0x07
OP_CHUNK_INDEX = 0x08
OP_STATISTICS = 0x0B
OP_METADATA = 0x0C
OP_METADATA_INDEX = 0x0D
OP_SUMMARY_OFFSET = 0x0E
OP_DATA_END = 0x0F

COMPRESSIONS = ("zstd", "lz4", "none")

# custom_data keys written by the recorder and the offline runner.
SCENARIO_NAME_KEY = "halfev.scenario"
SCENARIO_TEXT_KEY = "halfev.scenario_yaml"
# Name of the MCAP metadata record that mirrors custom_data inside the log, so
# that a bag whose metadata.yaml is lost can still be recovered with it.
MCAP_METADATA_NAME = "halfev"

DEFAULT_CHUNK_SIZE = 256 * 1024
DEFAULT_CHUNK_INTERVAL = 0.2

_INFINITE = {"sec": 9223372036, "nsec": 854775807}


class BagError(UserError):
    """A bag cannot be written, read or recovered; the message says which file and why."""


def qos_profile(reliability="reliable", history="keep_all", depth=0, durability="volatile"):
    """One offered QoS profile as rosbag2 (metadata version 9) stores it."""
    return {
        "history": history,
        "depth": int(depth),
        "reliability": reliability,
        "durability": durability,
        "deadline": dict(_INFINITE),
        "lifespan": dict(_INFINITE),
        "liveliness": "automatic",
        "liveliness_lease_duration": dict(_INFINITE),
        "avoid_ros_namespace_conventions": False,
    }


# The contract's lockstep rule: reliable, KEEP_ALL.
DEFAULT_QOS = (qos_profile(),)


# --------------------------------------------------------------------------
# Message definitions (rosbag2 "ros2msg" full text) and type hashes
# --------------------------------------------------------------------------

# Same field-type rule as rosbag2's definition cache: the first word of a line.
_FIELD_TYPE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")
_PRIMITIVES = frozenset((
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
    "int32", "uint32", "int64", "uint64", "string"))
_DELIMITER = "=" * 80 + "\n"


def _share_dirs(package):
    """Candidate ``share/<package>`` directories, in ament search order."""
    prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    prefixes.append(sys.prefix)
    try:
        spec = importlib.util.find_spec(package)
    except (ImportError, ValueError):
        spec = None
    if spec is not None and spec.origin:
        # <prefix>/lib/pythonX.Y/site-packages/<package>/__init__.py
        prefixes.append(os.path.normpath(os.path.join(os.path.dirname(spec.origin), *[".."] * 4)))
    return [os.path.join(p, "share", package) for p in prefixes]


def _split_type(type_name):
    parts = type_name.split("/")
    if len(parts) == 2:
        return parts[0], "msg", parts[1]
    if len(parts) == 3:
        return tuple(parts)
    raise BagError(f"message type {type_name!r} is not of the form pkg/msg/Name")


def _interface_file(type_name, ext):
    pkg, kind, name = _split_type(type_name)
    for share in _share_dirs(pkg):
        path = os.path.join(share, kind, name + ext)
        if os.path.isfile(path):
            return path
    return None


def message_definition(type_name):
    """Full ``ros2msg`` text of ``type_name`` with its dependencies, as rosbag2 stores it.

    The root definition comes first; every dependency follows once, depth first
    in sorted order, after an 80-``=`` line and ``MSG: pkg/Name``.
    """
    cache = {}
    seen = set()

    def load(name):
        if name not in cache:
            path = _interface_file(name, ".msg")
            if path is None:
                raise BagError(
                    f"no .msg file for {name!r} (looked in share/<pkg>/msg under "
                    f"AMENT_PREFIX_PATH and {sys.prefix}); install the message package")
            with open(path, encoding="utf-8") as f:
                text = f.read()
            pkg = _split_type(name)[0]
            deps = set()
            for match in _FIELD_TYPE.finditer(text):
                field_type = match.group(1)
                if field_type in _PRIMITIVES:
                    continue
                deps.add(field_type if "/" in field_type else f"{pkg}/{field_type}")
            cache[name] = (text, sorted(deps))
        return cache[name]

    def append(name, depth):
        if depth <= 0:
            raise BagError(f"message definition of {type_name!r} nests too deeply")
        text, deps = load(name)
        out = text
        for dep in deps:
            if dep not in seen:
                seen.add(dep)
                out += "\n" + _DELIMITER + "MSG: " + dep + "\n" + append(dep, depth - 1)
        return out

    return append(type_name, 50)


def type_description_hash(type_name):
    """``RIHS01_...`` hash of ``type_name`` from its generated JSON description, or ``""``."""
    path = _interface_file(type_name, ".json")
    if path is None:
        return ""
    import json
    with open(path, encoding="utf-8") as f:
        hashes = json.load(f).get("type_hashes", [])
    pkg, kind, name = _split_type(type_name)
    for entry in hashes:
        if entry.get("type_name") == f"{pkg}/{kind}/{name}":
            return entry.get("hash_string", "")
    return ""


# --------------------------------------------------------------------------
# MCAP writing
# --------------------------------------------------------------------------

def _s(text):
    raw = text.encode("utf-8")
    return struct.pack("<I", len(raw)) + raw


def _map(mapping):
    body = b"".join(_s(str(k)) + _s(str(v)) for k, v in mapping.items())
    return struct.pack("<I", len(body)) + body


def _record(opcode, content):
    return struct.pack("<BQ", opcode, len(content)) + content


_MSG_HEAD = struct.Struct("<BQHIQQ")  # opcode, length, channel, sequence, log, publish
_MSG_HEAD_SIZE = _MSG_HEAD.size  # 31
_MSG_FIXED = _MSG_HEAD_SIZE - 9  # record content before the payload: 22


def _compressor(compression, level):
    if compression == "zstd":
        if _zstd is None:
            raise BagError("compression 'zstd' needs the 'zstandard' Python package")
        # Level 1: fast enough for the 10 kHz graph, ratio close to the default.
        return _zstd.ZstdCompressor(level=1 if level is None else level).compress
    if compression == "lz4":
        if _lz4 is None:
            raise BagError("compression 'lz4' needs the 'lz4' Python package")
        return _lz4.compress
    if compression in ("none", "", None):
        return None
    raise BagError(f"unknown compression {compression!r}; "
                   f"expected one of {', '.join(COMPRESSIONS)}")


class _McapFile:
    """Minimal chunked, indexed MCAP writer with time-bounded chunks."""

    def __init__(self, path, compression="zstd", chunk_size=DEFAULT_CHUNK_SIZE,
                 chunk_interval=DEFAULT_CHUNK_INTERVAL, compression_level=None):
        self.path = path
        self.compression = "" if compression in ("none", "", None) else compression
        self._compress = _compressor(compression, compression_level)
        self.chunk_size = int(chunk_size)
        self._span_ns = int(chunk_interval * 1e9)
        self._wall_span = float(chunk_interval)
        self._f = open(path, "wb")
        self._f.write(MAGIC)
        self._f.write(_record(OP_HEADER, _s(PROFILE) + _s(LIBRARY)))
        self._schemas = {}       # id -> record bytes
        self._channels = {}      # id -> record bytes
        self._schema_ids = {}    # (name, encoding, data) -> id
        self._seq = {}           # channel id -> next sequence number
        self.counts = {}         # channel id -> messages written
        self.message_count = 0
        self.start_time = None
        self.end_time = None
        self._chunk_indexes = []
        self._metadata_indexes = []
        self._new_chunk()
        self._f.flush()

    # -- data section ---------------------------------------------------
    def _write_now(self, data):
        offset = self._f.tell()
        self._f.write(data)
        self._f.flush()
        return offset

    def add_schema(self, name, encoding, data):
        key = (name, encoding, data)
        if key not in self._schema_ids:
            sid = len(self._schemas) + 1
            rec = _record(OP_SCHEMA, struct.pack("<H", sid) + _s(name) + _s(encoding)
                          + struct.pack("<I", len(data)) + data)
            self._schemas[sid] = rec
            self._schema_ids[key] = sid
            # Outside chunks and flushed: a stream reader finds it even after a crash.
            self._write_now(rec)
        return self._schema_ids[key]

    def add_channel(self, topic, schema_id, message_encoding="cdr", metadata=None):
        cid = len(self._channels) + 1
        rec = _record(OP_CHANNEL, struct.pack("<HH", cid, schema_id) + _s(topic)
                      + _s(message_encoding) + _map(metadata or {}))
        self._channels[cid] = rec
        self._seq[cid] = 0
        self.counts[cid] = 0
        self._write_now(rec)
        return cid

    def add_metadata(self, name, mapping):
        rec = _record(OP_METADATA, _s(name) + _map(mapping))
        self._finish_chunk()  # keep the record between chunks
        offset = self._write_now(rec)
        self._metadata_indexes.append(
            _record(OP_METADATA_INDEX, struct.pack("<QQ", offset, len(rec)) + _s(name)))

    def _new_chunk(self):
        self._buf = bytearray()
        self._index = {}
        self._chunk_start = None
        self._chunk_end = None
        self._chunk_wall = None

    def _note_times(self, lo, hi):
        if self._chunk_start is None:
            self._chunk_start, self._chunk_end = lo, hi
            self._chunk_wall = time.monotonic()
        else:
            self._chunk_start = min(self._chunk_start, lo)
            self._chunk_end = max(self._chunk_end, hi)
        if self.start_time is None:
            self.start_time, self.end_time = lo, hi
        else:
            self.start_time = min(self.start_time, lo)
            self.end_time = max(self.end_time, hi)

    def write(self, cid, log_time, data, publish_time=None):
        """Append one message; close the chunk if it is full or old enough."""
        seq = self._seq[cid]
        self._seq[cid] = seq + 1
        buf = self._buf
        idx = self._index.get(cid)
        if idx is None:
            idx = self._index[cid] = ([], [])
        idx[0].append(log_time)
        idx[1].append(len(buf))
        buf += _MSG_HEAD.pack(OP_MESSAGE, _MSG_FIXED + len(data), cid, seq & 0xFFFFFFFF,
                              log_time, log_time if publish_time is None else publish_time)
        buf += data
        self.counts[cid] += 1
        self.message_count += 1
        # Inline time bookkeeping: this is the recorder's per-message hot path.
        if self._chunk_start is None:
            self._chunk_start = self._chunk_end = log_time
            self._chunk_wall = time.monotonic()
            if self.start_time is None:
                self.start_time = self.end_time = log_time
        else:
            if log_time < self._chunk_start:
                self._chunk_start = log_time
            elif log_time > self._chunk_end:
                self._chunk_end = log_time
        if log_time < self.start_time:
            self.start_time = log_time
        elif log_time > self.end_time:
            self.end_time = log_time
        if (len(buf) >= self.chunk_size or log_time - self._chunk_start >= self._span_ns
                or time.monotonic() - self._chunk_wall >= self._wall_span):
            self._finish_chunk()

    def write_batch(self, cid, log_times, payloads):
        """Append many messages of one channel: ``payloads`` is an ``(n, size)`` uint8 array."""
        log_times = np.ascontiguousarray(log_times, dtype=np.uint64).reshape(-1)
        payloads = np.ascontiguousarray(payloads, dtype=np.uint8)
        n = log_times.shape[0]
        if payloads.ndim != 2 or payloads.shape[0] != n:
            raise BagError(f"write_batch: payloads must be ({n}, size) uint8, got {payloads.shape}")
        size = payloads.shape[1]
        dtype = np.dtype([("op", "u1"), ("len", "<u8"), ("ch", "<u2"), ("seq", "<u4"),
                          ("log", "<u8"), ("pub", "<u8"), ("data", "u1", (size,))])
        rec_size = dtype.itemsize
        done = 0
        while done < n:
            if self._chunk_start is None:
                self._chunk_start = int(log_times[done])
                self._chunk_end = self._chunk_start
                self._chunk_wall = time.monotonic()
            room = max(1, (self.chunk_size - len(self._buf)) // rec_size)
            # Messages still inside the chunk's log-time span.
            limit = self._chunk_start + self._span_ns
            in_span = int(np.searchsorted(log_times[done:], limit, side="left"))
            k = max(1, min(n - done, room, in_span))
            recs = np.empty(k, dtype=dtype)
            recs["op"] = OP_MESSAGE
            recs["len"] = _MSG_FIXED + size
            recs["ch"] = cid
            seq0 = self._seq[cid]
            recs["seq"] = (np.arange(seq0, seq0 + k, dtype=np.uint64) & 0xFFFFFFFF)
            t = log_times[done:done + k]
            recs["log"] = t
            recs["pub"] = t
            recs["data"] = payloads[done:done + k]
            base = len(self._buf)
            self._buf += recs.tobytes()
            idx = self._index.setdefault(cid, ([], []))
            idx[0].extend(t.tolist())
            idx[1].extend(range(base, base + rec_size * k, rec_size))
            self._seq[cid] = seq0 + k
            self.counts[cid] += k
            self.message_count += k
            self._note_times(int(t.min()), int(t.max()))
            done += k
            if (len(self._buf) + rec_size > self.chunk_size
                    or int(t[-1]) + 1 - self._chunk_start >= self._span_ns
                    or time.monotonic() - self._chunk_wall >= self._wall_span):
                self._finish_chunk()

    def flush_if_due(self):
        """Close the open chunk if it has been open longer than the chunk interval (wall time)."""
        if self._chunk_wall is not None and time.monotonic() - self._chunk_wall >= self._wall_span:
            self._finish_chunk()

    def _finish_chunk(self):
        if not self._buf:
            return
        raw = bytes(self._buf)
        data = self._compress(raw) if self._compress else raw
        content = (struct.pack("<QQQI", self._chunk_start, self._chunk_end, len(raw),
                               zlib.crc32(raw))
                   + _s(self.compression) + struct.pack("<Q", len(data)))
        head = struct.pack("<BQ", OP_CHUNK, len(content) + len(data))
        chunk_offset = self._f.tell()
        self._f.write(head)
        self._f.write(content)
        self._f.write(data)
        chunk_length = len(head) + len(content) + len(data)
        index_offsets = {}
        index_start = self._f.tell()
        for cid in sorted(self._index):
            times, offsets = self._index[cid]
            pairs = np.empty((len(times), 2), dtype="<u8")
            pairs[:, 0] = times
            pairs[:, 1] = offsets
            body = np.ascontiguousarray(pairs, dtype="<u8").tobytes()
            index_offsets[cid] = self._f.tell()
            self._f.write(_record(OP_MESSAGE_INDEX, struct.pack("<HI", cid, len(body)) + body))
        index_length = self._f.tell() - index_start
        self._chunk_indexes.append(_record(
            OP_CHUNK_INDEX,
            struct.pack("<QQQQ", self._chunk_start, self._chunk_end, chunk_offset, chunk_length)
            + struct.pack("<I", 10 * len(index_offsets))
            + b"".join(struct.pack("<HQ", c, o) for c, o in index_offsets.items())
            + struct.pack("<Q", index_length) + _s(self.compression)
            + struct.pack("<QQ", len(data), len(raw))))
        # Hand the chunk to the OS now: a killed process then loses only the open chunk.
        self._f.flush()
        self._new_chunk()

    def close(self):
        if self._f is None:
            return
        self._finish_chunk()
        f = self._f
        f.write(_record(OP_DATA_END, struct.pack("<I", 0)))
        summary_start = f.tell()
        groups = []

        def group(opcode, records):
            if not records:
                return
            start = f.tell()
            for rec in records:
                f.write(rec)
            groups.append((opcode, start, f.tell() - start))

        group(OP_SCHEMA, list(self._schemas.values()))
        group(OP_CHANNEL, list(self._channels.values()))
        counts = b"".join(struct.pack("<HQ", c, n) for c, n in self.counts.items())
        stats = (struct.pack("<QHIIII", self.message_count, len(self._schemas), len(self._channels),
                             0, len(self._metadata_indexes), len(self._chunk_indexes))
                 + struct.pack("<QQ", self.start_time or 0, self.end_time or 0)
                 + struct.pack("<I", len(counts)) + counts)
        group(OP_STATISTICS, [_record(OP_STATISTICS, stats)])
        group(OP_CHUNK_INDEX, self._chunk_indexes)
        group(OP_METADATA_INDEX, self._metadata_indexes)
        summary_offset_start = f.tell()
        for opcode, start, length in groups:
            f.write(_record(OP_SUMMARY_OFFSET, struct.pack("<BQQ", opcode, start, length)))
        footer_head = struct.pack("<BQQQ", OP_FOOTER, 20, summary_start, summary_offset_start)
        f.flush()
        # Summary CRC covers the summary section and the footer up to the CRC field.
        with open(self.path, "rb") as r:
            r.seek(summary_start)
            crc = zlib.crc32(r.read())
        crc = zlib.crc32(footer_head, crc)
        f.write(footer_head + struct.pack("<I", crc))
        f.write(MAGIC)
        f.close()
        self._f = None


# --------------------------------------------------------------------------
# metadata.yaml
# --------------------------------------------------------------------------

class _Topic(NamedTuple):
    name: str
    type: str
    qos: tuple
    type_hash: str


def _metadata_dict(file_name, topics, counts, start, end, custom_data):
    """``metadata.yaml`` content (rosbag2 version 9) for one storage file."""
    start = start or 0
    duration = max(0, (end or 0) - start)
    total = int(sum(counts.get(t.name, 0) for t in topics))
    info = {
        "version": 9,
        "storage_identifier": "mcap",
        "duration": {"nanoseconds": duration},
        "starting_time": {"nanoseconds_since_epoch": start},
        "message_count": total,
        "topics_with_message_count": [
            {"topic_metadata": {"name": t.name, "type": t.type, "serialization_format": "cdr",
                                "offered_qos_profiles": [dict(q) for q in t.qos],
                                "type_description_hash": t.type_hash},
             "message_count": int(counts.get(t.name, 0))}
            for t in topics],
        # MCAP chunk compression is internal to the storage file; these fields
        # describe rosbag2's own file/message compression, which is not used.
        "compression_format": "",
        "compression_mode": "",
        "relative_file_paths": [file_name],
        "files": [{"path": file_name, "starting_time": {"nanoseconds_since_epoch": start},
                   "duration": {"nanoseconds": duration}, "message_count": total}],
        "custom_data": {str(k): str(v) for k, v in (custom_data or {}).items()},
        "ros_distro": os.environ.get("ROS_DISTRO", ""),
    }
    return {"rosbag2_bagfile_information": info}


class _PlainDumper(yaml.SafeDumper):
    """SafeDumper without anchors/aliases: rosbag2's yaml-cpp expects plain repeated maps."""

    def ignore_aliases(self, data):
        return True


def _dump_yaml(data):
    return yaml.dump(data, Dumper=_PlainDumper, sort_keys=False, default_flow_style=False,
                     allow_unicode=True, width=1 << 20)


def _write_yaml_atomic(path, data):
    tmp = path + ".tmp"
    with open(tmp, "w", encoding="utf-8") as f:
        f.write(_dump_yaml(data))
    os.replace(tmp, path)


def _qos_yaml(qos):
    return _dump_yaml([dict(q) for q in qos])


# --------------------------------------------------------------------------
# BagWriter
# --------------------------------------------------------------------------

class BagWriter:
    """Write a rosbag2 bag directory with one MCAP file.

    :param path_dir: bag directory to create; it must not exist or be empty.
    :param compression: MCAP chunk compression, ``"zstd"``, ``"lz4"`` or ``"none"``.
    :param chunk_size: close a chunk once it holds this many bytes (uncompressed).
    :param chunk_interval: also close a chunk once it spans this much log time or
        has been open this long in wall time, s. Bounds what a SIGKILL can lose.
    :param metadata: ``custom_data`` map for ``metadata.yaml`` (string values),
        e.g. :data:`SCENARIO_NAME_KEY` and :data:`SCENARIO_TEXT_KEY`.

    Use :meth:`add_topic` then :meth:`write` (or :meth:`write_batch`), and
    :meth:`close` (or a ``with`` block). ``metadata.yaml`` is written at open,
    after each new topic and at close.
    """

    def __init__(self, path_dir, compression="zstd", chunk_size=DEFAULT_CHUNK_SIZE,
                 chunk_interval=DEFAULT_CHUNK_INTERVAL, metadata=None, compression_level=None):
        path_dir = os.path.abspath(os.fspath(path_dir))
        if os.path.exists(path_dir) and (not os.path.isdir(path_dir) or os.listdir(path_dir)):
            raise BagError(f"bag output {path_dir!r} already exists and is not an empty "
                           "directory; choose a new path")
        if chunk_size <= 0 or chunk_interval <= 0:
            raise BagError(f"chunk_size ({chunk_size}) and chunk_interval ({chunk_interval}) "
                           "must be positive")
        _compressor(compression, compression_level)  # fail before creating anything
        os.makedirs(path_dir, exist_ok=True)
        self.path = path_dir
        self.file_name = os.path.basename(path_dir.rstrip(os.sep)) + "_0.mcap"
        self.custom_data = {str(k): str(v) for k, v in (metadata or {}).items()}
        self._topics = {}   # name -> _Topic
        self._cids = {}     # name -> channel id
        self._names = {}    # channel id -> name
        self._mcap = _McapFile(os.path.join(path_dir, self.file_name), compression,
                               chunk_size, chunk_interval, compression_level)
        if self.custom_data:
            self._mcap.add_metadata(MCAP_METADATA_NAME, self.custom_data)
        self._write_metadata()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    @property
    def topics(self):
        """Names of the topics added so far."""
        return list(self._topics)

    def add_topic(self, name, type_name, qos=None, definition=None):
        """Declare a topic; returns its channel id (also accepted by :meth:`write`).

        :param name: absolute topic name, e.g. ``/ev/hall``.
        :param type_name: ``pkg/msg/Name``.
        :param qos: offered QoS profiles: a list of rosbag2 QoS dicts (see
            :func:`qos_profile`); default reliable KEEP_ALL.
        :param definition: full ``ros2msg`` text; looked up from the ``.msg`` files if omitted.
        """
        if name in self._topics:
            raise BagError(f"topic {name!r} added twice to bag {self.path!r}")
        qos = tuple(DEFAULT_QOS if qos is None else qos)
        text = message_definition(type_name) if definition is None else definition
        type_hash = type_description_hash(type_name)
        sid = self._mcap.add_schema(type_name, "ros2msg", text.encode("utf-8"))
        meta = {"offered_qos_profiles": _qos_yaml(qos)}
        if type_hash:
            meta["topic_type_hash"] = type_hash
        cid = self._mcap.add_channel(name, sid, "cdr", meta)
        self._topics[name] = _Topic(name, type_name, qos, type_hash)
        self._cids[name] = cid
        self._names[cid] = name
        self._write_metadata()
        return cid

    def _cid(self, topic):
        try:
            return topic if isinstance(topic, int) else self._cids[topic]
        except KeyError:
            raise BagError(f"topic {topic!r} was not added to bag {self.path!r}; "
                           "call add_topic first") from None

    def write(self, topic, log_time_ns, cdr_bytes, publish_time_ns=None):
        """Write one serialized message (``bytes``) at ``log_time_ns`` (int ns)."""
        self._mcap.write(self._cid(topic), int(log_time_ns), cdr_bytes, publish_time_ns)

    def write_batch(self, topic, log_times_ns, payloads):
        """Write many messages of one topic at once.

        :param log_times_ns: ``(n,)`` int ns, non-decreasing.
        :param payloads: ``(n, size)`` uint8 array from :mod:`halfev_ros.io.cdr`.
        """
        self._mcap.write_batch(self._cid(topic), log_times_ns, payloads)

    def flush_if_due(self):
        """Close the open chunk if it is older than ``chunk_interval`` (call when idle)."""
        self._mcap.flush_if_due()

    def fast_writer(self):
        """The unchecked per-message write ``f(channel_id, log_time_ns: int, data: bytes)``
        for hot loops; ``channel_id`` is what :meth:`add_topic` returned."""
        return self._mcap.write

    def counts(self):
        """Messages written so far, per topic name."""
        return {self._names[c]: n for c, n in self._mcap.counts.items()}

    def _write_metadata(self):
        m = self._mcap
        _write_yaml_atomic(os.path.join(self.path, "metadata.yaml"), _metadata_dict(
            self.file_name, list(self._topics.values()), self.counts(), m.start_time,
            m.end_time, self.custom_data))

    def close(self):
        """Finish the MCAP file (summary, indexes, footer) and write the final metadata.yaml."""
        if self._mcap is None:
            return
        self._mcap.close()
        self._write_metadata()
        self._mcap = None


# --------------------------------------------------------------------------
# Reading
# --------------------------------------------------------------------------

def _metadata_path(bag_dir):
    return os.path.join(bag_dir, "metadata.yaml")


def read_metadata(bag_dir):
    """The ``rosbag2_bagfile_information`` map of ``metadata.yaml`` (``{}`` if missing)."""
    path = _metadata_path(os.fspath(bag_dir))
    if not os.path.isfile(path):
        return {}
    try:
        with open(path, encoding="utf-8") as f:
            data = yaml.safe_load(f) or {}
    except yaml.YAMLError as exc:
        raise BagError(f"{path}: not valid YAML ({exc})") from None
    return data.get("rosbag2_bagfile_information", {}) or {}


def mcap_path(bag):
    """The MCAP file of a bag directory (or ``bag`` itself if it is an ``.mcap`` file)."""
    bag = os.fspath(bag)
    if os.path.isfile(bag):
        return bag
    if not os.path.isdir(bag):
        raise BagError(f"bag {bag!r} does not exist")
    files = read_metadata(bag).get("relative_file_paths") or []
    files = [os.path.join(bag, f) for f in files if f.endswith(".mcap")]
    if not files:
        files = sorted(os.path.join(bag, f) for f in os.listdir(bag) if f.endswith(".mcap"))
    if not files:
        raise BagError(f"bag {bag!r} has no .mcap file")
    if len(files) > 1:
        raise BagError(f"bag {bag!r} has {len(files)} storage files; only single-file bags "
                       "are supported")
    if not os.path.isfile(files[0]):
        raise BagError(f"bag {bag!r}: storage file {files[0]!r} listed in metadata.yaml is missing")
    return files[0]


def custom_data(bag_dir):
    """The bag's ``custom_data`` map (from metadata.yaml, else the MCAP metadata record)."""
    data = read_metadata(bag_dir).get("custom_data") or {}
    if data:
        return {str(k): str(v) for k, v in data.items()}
    try:
        reader, f = _open_reader(bag_dir)
        with f:
            for rec in reader.iter_metadata():
                if rec.name == MCAP_METADATA_NAME:
                    return dict(rec.metadata)
    except BagError:
        pass
    return {}


class Scenario(NamedTuple):
    """Scenario stored in a bag: its name and the scenario+params YAML text."""
    name: str
    text: str


def read_scenario(bag_dir):
    """The :class:`Scenario` recorded in the bag's custom_data (empty strings if none)."""
    data = custom_data(bag_dir)
    return Scenario(data.get(SCENARIO_NAME_KEY, ""), data.get(SCENARIO_TEXT_KEY, ""))


def _open_reader(bag, decode=False):
    from mcap.reader import make_reader
    path = mcap_path(bag)
    from mcap.exceptions import McapError
    f = open(path, "rb")
    factories = []
    if decode:
        from mcap_ros2.decoder import DecoderFactory
        factories = [DecoderFactory()]
    try:
        return make_reader(f, decoder_factories=factories), f
    except (McapError, struct.error, EOFError, ValueError) as exc:
        f.close()
        raise BagError(f"{path}: not an MCAP file ({exc.__class__.__name__}: {exc})") from None


def _summary(bag):
    from mcap.exceptions import McapError
    reader, f = _open_reader(bag)
    try:
        summary = reader.get_summary()
    except (McapError, struct.error, EOFError, ValueError) as exc:
        f.close()
        raise BagError(f"{mcap_path(bag)}: cannot read the MCAP summary ({exc}); "
                       f"if the recorder was killed, run: halfev-bag recover {bag}") from None
    if summary is None:
        f.close()
        raise BagError(f"{mcap_path(bag)} has no summary (the writer did not finish); "
                       f"run: halfev-bag recover {bag}")
    return summary, f


def topic_types(bag):
    """``{topic: type}`` of the bag's channels."""
    summary, f = _summary(bag)
    f.close()
    return {ch.topic: summary.schemas[ch.schema_id].name for ch in summary.channels.values()}


def read_raw(bag, topics=None, start_ns=None, end_ns=None):
    """Yield ``(topic, type, log_time_ns, cdr_bytes)`` in log-time order."""
    summary, f = _summary(bag)
    from mcap.reader import make_reader
    with f:
        reader = make_reader(f)
        for schema, channel, message in reader.iter_messages(
                topics=list(topics) if topics is not None else None,
                start_time=start_ns, end_time=end_ns, log_time_order=True):
            yield channel.topic, schema.name, message.log_time, message.data


def read_messages(bag_dir, topics=None):
    """Yield ``(topic, type, log_time_ns, msg)`` in log-time order, decoded by mcap_ros2.

    ``msg`` is a dynamic object with the ROS field names (``msg.data``,
    ``msg.clock.sec`` ...). No ROS installation is needed.
    """
    _summary(bag_dir)[1].close()  # clear error for incomplete bags
    reader, f = _open_reader(bag_dir, decode=True)
    with f:
        for schema, channel, message, decoded in reader.iter_decoded_messages(
                topics=list(topics) if topics is not None else None, log_time_order=True):
            yield channel.topic, schema.name, message.log_time, decoded


class TopicArrays(NamedTuple):
    """Samples of one topic: ``time_ns`` ``(n,)`` int64 log times, ``data`` ``(n,)`` or
    ``(n, k)`` values, ``labels`` the layout labels of a multi-array (``()`` if none)."""
    time_ns: np.ndarray
    data: np.ndarray
    labels: tuple

    @property
    def time(self):
        """Log times in seconds."""
        return self.time_ns * 1e-9


ARRAY_TYPES = ("std_msgs/msg/Float64", "std_msgs/msg/Float64MultiArray",
               "std_msgs/msg/UInt8MultiArray", "rosgraph_msgs/msg/Clock")


def _parse_multiarray_head(row):
    """(labels, data count, offset of first element) of a serialized multi-array."""
    if row[1] & 1 == 0:
        raise BagError("big-endian CDR is not supported by read_arrays")
    buf = row.tobytes()
    pos = 4
    ndims = struct.unpack_from("<I", buf, pos)[0]
    pos += 4
    labels = []
    for _ in range(ndims):
        pos += (-(pos - 4)) % 4
        n = struct.unpack_from("<I", buf, pos)[0]
        labels.append(buf[pos + 4:pos + 4 + n].rstrip(b"\x00").decode("utf-8", "replace"))
        pos += 4 + n
        pos += (-(pos - 4)) % 4
        pos += 8  # size, stride
    pos += (-(pos - 4)) % 4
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
    if comp == "zstd":
        if _zstd is None:
            raise BagError("reading zstd chunks needs the 'zstandard' Python package")
        return _zstd.ZstdDecompressor().decompress(data, max_output_size=size)
    if comp == "lz4":
        if _lz4 is None:
            raise BagError("reading lz4 chunks needs the 'lz4' Python package")
        return _lz4.decompress(data)
    if comp:
        raise BagError(f"{path}: unsupported chunk compression {comp!r}")
    return data


def _payloads(bag, topic):
    """Type, log times and payload rows of one topic, gathered through the message indexes."""
    summary, f = _summary(bag)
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
            nbytes = struct.unpack("<I", _read_at(f, off + 11, 4, "message index"))[0]
            pairs = np.frombuffer(_read_at(f, off + 15, nbytes, "message index"),
                                  dtype="<u8").reshape(-1, 2)
            if not len(pairs):
                continue
            rec = _read_at(f, ci.chunk_start_offset, ci.chunk_length, "chunk")
            pos = 9 + 28  # record head, then start, end, uncompressed size, crc
            clen = struct.unpack_from("<I", rec, pos)[0]
            comp = rec[pos + 4:pos + 4 + clen].decode()
            pos += 4 + clen
            dlen = struct.unpack_from("<Q", rec, pos)[0]
            chunk = np.frombuffer(_decompress(comp, rec[pos + 8:pos + 8 + dlen],
                                              ci.uncompressed_size, f.name), dtype=np.uint8)
            offs = pairs[:, 1].astype(np.int64)
            rec_len = np.ascontiguousarray(chunk[offs[:, None] + np.arange(1, 9)]).view("<u8")
            size = rec_len.reshape(-1).astype(np.int64) - _MSG_FIXED
            times.append(pairs[:, 0].astype(np.int64))
            if np.all(size == size[0]):
                rows.append(chunk[offs[:, None] + _MSG_HEAD_SIZE + np.arange(size[0])])
            else:
                rows.extend(chunk[o + _MSG_HEAD_SIZE:o + _MSG_HEAD_SIZE + s][None, :]
                            for o, s in zip(offs, size))
    t = np.concatenate(times) if times else np.zeros(0, dtype=np.int64)
    return type_name, t, rows


def read_arrays(bag, topic):
    """Fast numeric read of one topic as :class:`TopicArrays` (log-time order).

    Supported types: :data:`ARRAY_TYPES`. Float64 gives ``(n,)`` values, Clock
    ``(n,)`` sim times in s, the multi-arrays ``(n, k)`` (every message must
    carry the same number of elements). Uses the MCAP indexes, so the bag must
    be complete (run :func:`recover` first on a killed recording).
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
    raw = np.concatenate(rows) if rows else np.zeros((0, 12), dtype=np.uint8)
    if raw.shape[0] and not np.all(raw[:, 1] & 1):
        raise BagError(f"read_arrays: {topic!r} holds big-endian CDR, which is not supported")
    order = np.argsort(t, kind="stable") if np.any(np.diff(t) < 0) else None
    if order is not None:
        t, raw = t[order], raw[order]
    labels = ()
    if type_name == "std_msgs/msg/Float64":
        data = np.ascontiguousarray(raw[:, 4:12]).view("<f8").reshape(-1)
    elif type_name == "rosgraph_msgs/msg/Clock":
        sec = np.ascontiguousarray(raw[:, 4:8]).view("<i4").reshape(-1).astype(np.float64)
        nsec = np.ascontiguousarray(raw[:, 8:12]).view("<u4").reshape(-1).astype(np.float64)
        data = sec + nsec * 1e-9
    else:
        width, align, dtype = ((8, 8, "<f8") if type_name.endswith("Float64MultiArray")
                               else (1, 1, "u1"))
        if not raw.shape[0]:
            return TopicArrays(t, np.zeros((0, 0), dtype=dtype), ())
        labels, count, pos = _parse_multiarray_head(raw[0])
        counts = np.ascontiguousarray(raw[:, pos - 4:pos]).view("<u4").reshape(-1)
        if np.any(counts != count):
            raise BagError(f"read_arrays: messages on {topic!r} have different element counts")
        start = pos + (-(pos - 4)) % align
        data = np.ascontiguousarray(raw[:, start:start + width * count]).view(dtype)
        data = data.reshape(raw.shape[0], count)
    return TopicArrays(t, data, labels)


# --------------------------------------------------------------------------
# Inspection and export
# --------------------------------------------------------------------------

def info(bag):
    """Summary of a complete bag as a dict (topics with type and count, times in ns)."""
    summary, f = _summary(bag)
    f.close()
    meta = read_metadata(bag) if os.path.isdir(os.fspath(bag)) else {}
    qos = {}
    for entry in meta.get("topics_with_message_count") or []:
        tm = entry.get("topic_metadata", {})
        qos[tm.get("name")] = tm.get("offered_qos_profiles")
    stats = summary.statistics
    counts = dict(stats.channel_message_counts) if stats else {}
    topics = []
    for ch in sorted(summary.channels.values(), key=lambda c: c.topic):
        topics.append({"name": ch.topic, "type": summary.schemas[ch.schema_id].name,
                       "count": int(counts.get(ch.id, 0)),
                       "serialization_format": ch.message_encoding,
                       "offered_qos_profiles": qos.get(ch.topic)})
    path = mcap_path(bag)
    start = stats.message_start_time if stats else 0
    end = stats.message_end_time if stats else 0
    return {
        "path": os.fspath(bag),
        "files": [os.path.basename(path)],
        "size": os.path.getsize(path),
        "storage_identifier": "mcap",
        "ros_distro": meta.get("ros_distro", ""),
        "start_ns": start,
        "end_ns": end,
        "duration_ns": end - start,
        "message_count": int(stats.message_count) if stats else 0,
        "chunk_count": int(stats.chunk_count) if stats else 0,
        "compression": sorted({c.compression or "none" for c in summary.chunk_indexes}),
        "topics": topics,
        "custom_data": meta.get("custom_data") or {},
    }


def _size_text(n):
    for unit in ("B", "KiB", "MiB", "GiB"):
        if n < 1024 or unit == "GiB":
            return f"{n:.1f} {unit}" if unit != "B" else f"{n} B"
        n /= 1024.0


def format_info(data):
    """``ros2 bag info``-style text for the dict returned by :func:`info`."""
    lines = [
        f"Files:             {', '.join(data['files'])}",
        f"Bag size:          {_size_text(data['size'])}",
        f"Storage id:        {data['storage_identifier']}",
        f"ROS Distro:        {data['ros_distro'] or 'unknown'}",
        f"Duration:          {data['duration_ns'] / 1e9:.9f}s",
        f"Start:             {data['start_ns'] / 1e9:.9f} s (log time)",
        f"End:               {data['end_ns'] / 1e9:.9f} s (log time)",
        f"Messages:          {data['message_count']}",
        f"Chunks:            {data['chunk_count']} ({', '.join(data['compression']) or 'none'})",
    ]
    width = max((len(t["name"]) for t in data["topics"]), default=0)
    type_width = max((len(t["type"]) for t in data["topics"]), default=0)
    for i, t in enumerate(data["topics"]):
        head = "Topic information: " if i == 0 else " " * 19
        lines.append(f"{head}Topic: {t['name']:<{width}} | Type: {t['type']:<{type_width}} | "
                     f"Count: {t['count']} | Serialization Format: {t['serialization_format']}")
    if not data["topics"]:
        lines.append("Topic information: (none)")
    custom = data.get("custom_data") or {}
    if custom:
        lines.append("Custom data:       " + ", ".join(
            f"{k} ({len(str(v))} chars)" if "\n" in str(v) or len(str(v)) > 60 else f"{k}: {v}"
            for k, v in custom.items()))
    return "\n".join(lines)


def csv_columns(topic, arrays):
    """CSV column names of one topic's :class:`TopicArrays` (labels where the layout has them)."""
    if arrays.data.ndim == 1:
        return [topic]
    if arrays.labels and len(arrays.labels) == arrays.data.shape[1]:
        return [f"{topic}.{label}" for label in arrays.labels]
    return [f"{topic}[{i}]" for i in range(arrays.data.shape[1])]


def export_csv(bag, topics, out):
    """Write the numeric topics to a CSV file, one row per distinct log time.

    Each column holds the latest value of its topic at or before the row's time
    (sample and hold, as a subscriber sees it); empty before the first message.
    Column names: ``time`` (s), then ``topic`` for scalars, ``topic.label`` or
    ``topic[i]`` for multi-arrays. Returns the number of rows written.
    """
    series = [(topic, read_arrays(bag, topic)) for topic in topics]
    if not series:
        raise BagError("export_csv: no topics given")
    times = np.unique(np.concatenate([a.time_ns for _, a in series]))
    header = ["time"]
    blocks = []
    for topic, a in series:
        header += csv_columns(topic, a)
        values = a.data.reshape(a.data.shape[0], -1).astype(np.float64)
        idx = np.searchsorted(a.time_ns, times, side="right") - 1
        block = np.full((times.shape[0], values.shape[1]), np.nan)
        ok = idx >= 0
        block[ok] = values[idx[ok]]
        blocks.append(block)
    table = np.hstack(blocks) if blocks else np.zeros((times.shape[0], 0))
    with open(out, "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(header)
        for t, row in zip(times, table):
            w.writerow([f"{t / 1e9:.9f}"] + ["" if np.isnan(v) else repr(float(v)) for v in row])
    return int(times.shape[0])


# --------------------------------------------------------------------------
# Recovery
# --------------------------------------------------------------------------

class RecoverResult(NamedTuple):
    """Outcome of :func:`recover`."""
    recovered: bool          # a new storage file was written
    message_count: int       # messages in the (new) storage file
    counts: dict             # per topic
    truncated_path: str      # where the original file was kept ("" if untouched)
    stopped: str             # why reading the original stopped


def _is_complete(path):
    try:
        summary, f = _summary(path)
        f.close()
    except BagError:
        return False
    with open(path, "rb") as f:
        f.seek(-len(MAGIC), os.SEEK_END)
        return f.read() == MAGIC and summary is not None


def recover(bag_dir, compression="zstd"):
    """Make a killed recording readable again; never destroys data.

    The MCAP file is read front to back with a stream reader (no index needed)
    until the first incomplete record; everything read is written to a new,
    complete MCAP file under the original name, the original is kept as
    ``<name>.mcap.truncated``, and ``metadata.yaml`` is regenerated (keeping its
    custom_data and QoS). A bag that is already complete is left alone (only a
    missing metadata.yaml is rewritten).
    """
    from mcap.records import Channel, DataEnd, Footer, Message, Metadata, Schema
    from mcap.stream_reader import StreamReader

    bag_dir = os.path.abspath(os.fspath(bag_dir))
    if not os.path.isdir(bag_dir):
        raise BagError(f"recover: {bag_dir!r} is not a bag directory")
    path = mcap_path(bag_dir)
    old_meta = read_metadata(bag_dir)
    old_custom = dict(old_meta.get("custom_data") or {})
    old_qos = {}
    for entry in old_meta.get("topics_with_message_count") or []:
        tm = entry.get("topic_metadata", {})
        if tm.get("offered_qos_profiles"):
            old_qos[tm.get("name")] = tm["offered_qos_profiles"]

    if _is_complete(path):
        data = info(bag_dir)
        counts = {t["name"]: t["count"] for t in data["topics"]}
        if not os.path.isfile(_metadata_path(bag_dir)):
            topics = [_Topic(t["name"], t["type"], tuple(old_qos.get(t["name"]) or DEFAULT_QOS),
                             type_description_hash(t["type"])) for t in data["topics"]]
            _write_yaml_atomic(_metadata_path(bag_dir), _metadata_dict(
                os.path.basename(path), topics, counts, data["start_ns"], data["end_ns"],
                old_custom))
        return RecoverResult(False, data["message_count"], counts, "", "file is complete")

    truncated = path + ".truncated"
    if os.path.exists(truncated):
        raise BagError(f"recover: {truncated!r} already exists; move it away first "
                       "(it may hold the only copy of an earlier recording)")
    os.rename(path, truncated)
    out = _McapFile(path, compression)
    schema_map, channel_map, topics = {}, {}, {}
    custom = {}
    stopped = "end of file"
    try:
        with open(truncated, "rb") as f:
            try:
                for rec in StreamReader(f).records:
                    if isinstance(rec, Message):
                        cid = channel_map.get(rec.channel_id)
                        if cid is None:
                            continue  # channel record lost: cannot name the topic
                        out.write(cid, rec.log_time, rec.data, rec.publish_time)
                    elif isinstance(rec, Schema):
                        schema_map[rec.id] = (out.add_schema(rec.name, rec.encoding, rec.data),
                                              rec.name)
                    elif isinstance(rec, Channel):
                        if rec.id in channel_map or rec.schema_id not in schema_map:
                            continue
                        sid, type_name = schema_map[rec.schema_id]
                        meta = dict(rec.metadata)
                        channel_map[rec.id] = out.add_channel(rec.topic, sid, rec.message_encoding,
                                                              meta)
                        try:
                            qos = yaml.safe_load(meta.get("offered_qos_profiles", "")) or None
                        except yaml.YAMLError:
                            qos = None
                        qos = tuple(old_qos.get(rec.topic) or qos or DEFAULT_QOS)
                        topics[channel_map[rec.id]] = _Topic(
                            rec.topic, type_name, qos, meta.get("topic_type_hash", ""))
                    elif isinstance(rec, Metadata):
                        if rec.name == MCAP_METADATA_NAME:
                            custom.update(rec.metadata)
                        out.add_metadata(rec.name, dict(rec.metadata))
                    elif isinstance(rec, (DataEnd, Footer)):
                        stopped = "data section complete"
                        break
            except Exception as exc:  # noqa: BLE001 - any decoding failure marks the cut
                stopped = f"stopped at byte {f.tell()} of {os.path.getsize(truncated)}: " \
                          f"{type(exc).__name__} {exc}".strip()
    finally:
        out.close()
    custom.update(old_custom)
    counts = {topics[c].name: n for c, n in out.counts.items() if c in topics}
    _write_yaml_atomic(_metadata_path(bag_dir), _metadata_dict(
        os.path.basename(path), list(topics.values()), counts, out.start_time, out.end_time,
        custom))
    return RecoverResult(True, out.message_count, counts, truncated, stopped)


def scan(bag):
    """Count the messages readable front to back, without indexes (works on killed recordings).

    :returns: ``(counts, complete, stopped)``: messages per topic, whether the
        file is a complete MCAP, and why reading stopped.
    """
    from mcap.records import Channel, DataEnd, Footer, Message
    from mcap.stream_reader import StreamReader
    path = mcap_path(bag)
    names, counts = {}, {}
    stopped = "end of file"
    with open(path, "rb") as f:
        try:
            for rec in StreamReader(f).records:
                if isinstance(rec, Message):
                    name = names.get(rec.channel_id)
                    if name is not None:
                        counts[name] += 1
                elif isinstance(rec, Channel):
                    names[rec.id] = rec.topic
                    counts.setdefault(rec.topic, 0)
                elif isinstance(rec, (DataEnd, Footer)):
                    stopped = "data section complete"
                    break
        except Exception as exc:  # noqa: BLE001 - any decoding failure marks the cut
            stopped = f"stopped at byte {f.tell()} of {os.path.getsize(path)}: " \
                      f"{type(exc).__name__} {exc}".strip()
    return counts, _is_complete(path), stopped
