# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Reading bags: storage file, summary, messages (raw or decoded), scenario, info, scan.

Reading needs no ROS installation: ``mcap`` reads the file and ``mcap_ros2``
decodes CDR messages from the ``ros2msg`` schemas stored in the bag.
"""

from __future__ import annotations

import os
import struct
from collections.abc import Iterable, Iterator, Mapping
from typing import IO, TYPE_CHECKING, Any, NamedTuple

from halfev_ros.io.bag import integrity
from halfev_ros.io.bag.base import MAGIC, BagError, BagIncompleteError, BagPath, NotMcapError
from halfev_ros.io.bag.metadata import (
    MCAP_METADATA_NAME,
    RECORDING_METADATA_NAME,
    SCENARIO_NAME_KEY,
    SCENARIO_TEXT_KEY,
    read_metadata,
)

if TYPE_CHECKING:   # mcap is imported where a bag is read
    from mcap.reader import McapReader
    from mcap.summary import Summary


SIM_OUTPUTS = ("trajectory.npz", "summary.json")   # what halfev-sim writes without a bag


def sim_run_without_bag(folder: str) -> str:
    """A hint ("; ...") when ``folder`` holds a ``halfev-sim`` run written without a bag,
    else ""."""
    if all(os.path.isfile(os.path.join(folder, f)) for f in SIM_OUTPUTS):
        return (f"; {folder!r} holds a halfev-sim run written without a bag (halfev-sim "
                "--format mcap or --format both writes one into OUT/bag)")
    return ""


def mcap_path(bag: BagPath) -> str:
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
        # halfev-launch --record DIR with several vehicles: one bag per vehicle in DIR/<ns>
        subs = sorted(d for d in os.listdir(bag)
                      if os.path.isfile(os.path.join(bag, d, "metadata.yaml")))
        where = (f"; it holds the bags {', '.join(os.path.join(bag, d) for d in subs)}"
                 if subs else sim_run_without_bag(bag))
        raise BagError(f"bag {bag!r} has no .mcap file{where}")
    if len(files) > 1:
        raise BagError(f"bag {bag!r} has {len(files)} storage files; only single-file bags "
                       "are supported")
    if not os.path.isfile(files[0]):
        raise BagError(f"bag {bag!r}: storage file {files[0]!r} listed in metadata.yaml "
                       "is missing")
    return files[0]


def open_reader(bag: BagPath, decode: bool = False) -> tuple[McapReader, IO[bytes]]:
    """``(mcap reader, open file)`` of a bag; ``decode`` adds the mcap_ros2 decoder."""
    from mcap.exceptions import McapError
    from mcap.reader import make_reader
    path = mcap_path(bag)
    f = open(path, "rb")  # noqa: SIM115 - closed by its owner
    factories = []
    if decode:
        from mcap_ros2.decoder import DecoderFactory
        factories = [DecoderFactory()]
    try:
        return make_reader(f, decoder_factories=factories), f
    except (McapError, struct.error, EOFError, ValueError) as exc:
        f.close()
        raise NotMcapError(f"{path}: not an MCAP file ({exc.__class__.__name__}: {exc}); "
                           "expected a rosbag2 bag directory or an .mcap file") from None


# real path of a storage file -> (its identity, its summary, where reading it left the file):
# a report reads the summary of one bag a dozen times
_SUMMARIES: dict[str, tuple[tuple[int, int, int, int], Summary, int]] = {}


def _identity(f: IO[bytes]) -> tuple[int, int, int, int]:
    """(device, inode, size, mtime) of an open file: a rewritten file has another one."""
    st = os.fstat(f.fileno())
    return st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns


def _known_summary(path: str) -> tuple[Summary, IO[bytes]] | None:
    """The summary read earlier from the file at ``path``, with the file opened and
    positioned as then, if the file is still the same; else None."""
    known = _SUMMARIES.get(os.path.realpath(path))
    if known is None:
        return None
    f = open(path, "rb")  # noqa: SIM115 - closed by its owner
    if _identity(f) != known[0]:
        f.close()
        return None
    f.seek(known[2])
    return known[1], f


def read_summary(bag: BagPath, verify: bool = True) -> tuple[Summary, IO[bytes]]:
    """``(summary, open file)`` of a complete bag; a clear error names ``recover`` otherwise.

    ``verify`` checks the file's CRCs and message indexes first (once per file
    and process, see :mod:`halfev_ros.io.bag.integrity`) and raises
    :class:`~halfev_ros.io.bag.integrity.BagCorruptError` on any damage. The summary
    of a file is parsed once per process while the file stays the same (identity
    as in :mod:`~halfev_ros.io.bag.integrity`); callers must not change it.
    """
    from mcap.exceptions import McapError
    _check_ends(bag)
    known = _known_summary(mcap_path(bag))
    if known is not None:
        summary, f = known
    else:
        reader, f = open_reader(bag)
        try:
            parsed = reader.get_summary()
        except (McapError, struct.error, EOFError, ValueError, KeyError) as exc:
            f.close()
            raise BagIncompleteError(
                f"{mcap_path(bag)}: cannot read the MCAP summary ({exc}); "
                f"if the recorder was killed, run: halfev-bag recover {bag}") from None
        if parsed is None:
            f.close()
            raise BagIncompleteError(f"{mcap_path(bag)} has no summary (the writer did not "
                                     f"finish); run: halfev-bag recover {bag}")
        summary = parsed
        _SUMMARIES[os.path.realpath(mcap_path(bag))] = (_identity(f), summary, f.tell())
    if verify:
        pos = f.tell()
        try:
            integrity.check(mcap_path(bag), summary, f, os.fspath(bag))
        except BaseException:
            f.close()
            raise
        f.seek(pos)  # callers read on from where the summary left the file
    return summary, f


# Bytes of the smallest complete MCAP file: magic, header record, footer record, magic.
MIN_COMPLETE_BYTES = 8 + 17 + 29 + 8


def _check_ends(bag):
    """Refuse a file too short to be complete or whose closing magic is wrong, naming the file
    and what is wrong (a seek before the start would be a bare "Invalid argument")."""
    path = mcap_path(bag)
    try:
        size = os.path.getsize(path)
        with open(path, "rb") as f:
            head = f.read(len(MAGIC))
            f.seek(max(size - len(MAGIC), 0))
            tail = f.read(len(MAGIC))
    except OSError as exc:
        raise BagError(f"{path}: cannot read ({exc.strerror})") from None
    if head != MAGIC:
        return   # open_reader names a file that is not MCAP at all
    if size < MIN_COMPLETE_BYTES:
        raise BagIncompleteError(
            f"{path}: only {size} bytes, too short for a complete MCAP file (that has "
            f"at least {MIN_COMPLETE_BYTES}); if the recorder was killed, run: halfev-bag "
            f"recover {bag}")
    if tail != MAGIC:
        raise BagIncompleteError(
            f"{path}: its last {len(MAGIC)} bytes are not the closing MCAP magic (the file is cut "
            f"or damaged at its end); run: halfev-bag recover {bag}")


def _read_error(bag, exc):
    return BagError(f"{mcap_path(bag)}: cannot be read ({type(exc).__name__}: {exc}); "
                    f"try: halfev-bag recover {bag}")


def is_complete(path: str | os.PathLike[str]) -> bool:
    """Whether the MCAP file at ``path`` has its summary and closing magic."""
    try:
        summary, f = read_summary(path, verify=False)
        f.close()
    except BagError:
        return False
    with open(path, "rb") as f:
        f.seek(-len(MAGIC), os.SEEK_END)
        return f.read() == MAGIC and summary is not None


def custom_data(bag_dir: BagPath) -> dict[str, str]:
    """The bag's ``custom_data`` map (from metadata.yaml, else the MCAP metadata record)."""
    data = read_metadata(bag_dir).get("custom_data") or {}
    if data:
        return {str(k): str(v) for k, v in data.items()}
    from mcap.exceptions import McapError
    try:
        reader, f = open_reader(bag_dir)
        with f:
            for rec in reader.iter_metadata():
                if rec.name == MCAP_METADATA_NAME:
                    return dict(rec.metadata)
    except (BagError, McapError, struct.error, EOFError, ValueError):
        pass  # no readable record: the other readers report what is wrong with the file
    return {}


def recording_counts(bag_dir: BagPath) -> dict[str, dict[str, int]] | None:
    """The recorder's own counts, per topic (``received``, ``written``, tick topics also
    ``published``), from the record it writes as it closes the bag; None when the bag has
    none (a recorder killed, or not ours)."""
    import json

    from mcap.exceptions import McapError
    reader, f = open_reader(bag_dir)   # BagError naming the bag
    with f:
        try:
            records = [r for r in reader.iter_metadata() if r.name == RECORDING_METADATA_NAME]
        except (McapError, struct.error, EOFError, ValueError):
            return None   # no summary to find it by: a bag its recorder did not close
    if not records:
        return None
    out = {}
    for topic, text in records[-1].metadata.items():
        try:
            counts = json.loads(text)
            out[topic] = {str(k): int(v) for k, v in counts.items()}
        except (ValueError, TypeError, AttributeError):
            raise BagError(f"{bag_dir}: record {RECORDING_METADATA_NAME}, topic {topic}: "
                           f"expected a JSON object of counts, got {text!r}") from None
    return out


class RecordedScenario(NamedTuple):
    """Scenario stored in a bag: its name and the scenario+params YAML text."""
    name: str
    text: str


def read_scenario(bag_dir: BagPath) -> RecordedScenario:
    """The :class:`RecordedScenario` in the bag's custom_data (empty strings if none)."""
    data = custom_data(bag_dir)
    return RecordedScenario(data.get(SCENARIO_NAME_KEY, ""), data.get(SCENARIO_TEXT_KEY, ""))


def topic_types(bag: BagPath) -> dict[str, str]:
    """``{topic: type}`` of the bag's channels."""
    summary, f = read_summary(bag)
    f.close()
    return {ch.topic: summary.schemas[ch.schema_id].name for ch in summary.channels.values()}


def read_raw(bag: BagPath, topics: Iterable[str] | None = None, start_ns: int | None = None,
             end_ns: int | None = None) -> Iterator[tuple[str, str, int, bytes]]:
    """Yield ``(topic, type, log_time_ns, cdr_bytes)`` in log-time order."""
    from mcap.exceptions import McapError
    from mcap.reader import make_reader
    _, f = read_summary(bag)
    with f:
        f.seek(0)  # the reader starts with the magic
        reader = make_reader(f)
        try:
            for schema, channel, message in reader.iter_messages(
                    topics=list(topics) if topics is not None else None,
                    start_time=start_ns, end_time=end_ns, log_time_order=True):
                name = schema.name if schema is not None else ""   # a schemaless channel
                yield channel.topic, name, message.log_time, message.data
        except (McapError, struct.error, EOFError, ValueError) as exc:
            raise _read_error(bag, exc) from None


def read_messages(bag_dir: BagPath, topics: Iterable[str] | None = None
                  ) -> Iterator[tuple[str, str, int, Any]]:
    """Yield ``(topic, type, log_time_ns, msg)`` in log-time order, decoded by mcap_ros2.

    ``msg`` is a dynamic object with the ROS field names (``msg.data``,
    ``msg.clock.sec`` ...). No ROS installation is needed.
    """
    from mcap.exceptions import McapError
    read_summary(bag_dir)[1].close()  # clear error for incomplete or damaged bags
    reader, f = open_reader(bag_dir, decode=True)
    with f:
        try:
            for schema, channel, message, decoded in reader.iter_decoded_messages(
                    topics=list(topics) if topics is not None else None, log_time_order=True):
                name = schema.name if schema is not None else ""
                yield channel.topic, name, message.log_time, decoded
        except (McapError, struct.error, EOFError, ValueError) as exc:
            raise _read_error(bag_dir, exc) from None


def info(bag: BagPath) -> dict[str, Any]:
    """Summary of a complete bag as a dict (topics with type and count, times in ns)."""
    summary, f = read_summary(bag)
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


def format_info(data: Mapping[str, Any]) -> str:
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


def scan(bag: BagPath) -> tuple[dict[str, int], bool, str]:
    """Count the messages readable front to back, without indexes (works on killed recordings).

    :returns: ``(counts, complete, stopped)``: messages per topic, whether the
        file is a complete MCAP, and why reading stopped.
    """
    from mcap.records import Channel, DataEnd, Footer, Message
    from mcap.stream_reader import StreamReader
    path = mcap_path(bag)
    names: dict[int, str] = {}
    counts: dict[str, int] = {}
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
    return counts, is_complete(path), stopped
