# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Crash and damage recovery: a killed or damaged recording made into a complete bag.

The original file is never changed: the new file is written beside it
(``<name>.mcap.recovering``) and only when it is complete is the original
renamed to ``<name>.mcap.truncated`` (killed recording) or
``<name>.mcap.damaged`` (CRC or index damage) and the new file put in its
place. A failure (full disk ...) removes the half-written copy, so the bag
is as before and ``recover`` can run again. A recover holds a lock on the bag
folder: a second one on the same bag is refused at once (one line), not raced.
"""

import contextlib
import os
from typing import NamedTuple

import yaml

from halfev_ros.config.yamlsafe import load_yaml
from halfev_ros.io.atomic import LockedError, exclusive_lock
from halfev_ros.io.bag.base import MAGIC, BagError, BagPath, BagStorageError, NotMcapError
from halfev_ros.io.bag.integrity import Damage, find_damage, summary_is_sound
from halfev_ros.io.bag.metadata import (
    DEFAULT_QOS,
    MCAP_METADATA_NAME,
    Topic,
    dump_yaml,
    metadata_dict,
    metadata_path,
    offered_qos,
    read_metadata,
    write_metadata,
)
from halfev_ros.io.bag.msgdefs import type_description_hash
from halfev_ros.io.bag.reader import info, is_complete, mcap_path, read_summary
from halfev_ros.io.bag.writer import McapWriter

WORK_SUFFIX = ".recovering"
TRUNCATED_SUFFIX = ".truncated"
DAMAGED_SUFFIX = ".damaged"
# Chunk record bytes before the compression string: head 9, times 16, size 8, crc 4, length 4.
_CHUNK_HEAD = 9 + 16 + 8 + 4 + 4
_CHUNK_DATA_LENGTH = 8


class RecoverResult(NamedTuple):
    """Outcome of :func:`recover`."""
    recovered: bool          # a new storage file was written
    message_count: int       # messages in the (new) storage file
    counts: dict             # per topic
    truncated_path: str      # where the original file was kept ("" if untouched)
    stopped: str             # why reading the original stopped
    dropped: tuple = ()      # the chunks left out (:class:`Damage`), unreadable or failing CRC


class _Copy:
    """Records of a cut or damaged MCAP file copied into a new one, in file order."""

    def __init__(self, out, old_qos):
        self.out = out
        self.old_qos = old_qos
        self.schemas = {}    # old schema id -> (new id, type name)
        self.channels = {}   # old channel id -> new channel id
        self.topics = {}     # new channel id -> Topic
        self.custom = {}     # the halfev metadata record
        self.dropped = []    # Damage of the chunks left out

    def schema(self, rec):
        if rec.id not in self.schemas:
            self.schemas[rec.id] = (self.out.add_schema(rec.name, rec.encoding, rec.data),
                                    rec.name)

    def channel(self, rec):
        if rec.id in self.channels or rec.schema_id not in self.schemas:
            return
        sid, type_name = self.schemas[rec.schema_id]
        meta = dict(rec.metadata)
        cid = self.channels[rec.id] = self.out.add_channel(rec.topic, sid, rec.message_encoding,
                                                           meta)
        try:
            qos = load_yaml(meta.get("offered_qos_profiles", "")) or None
        except yaml.YAMLError:
            qos = None
        qos = tuple(self.old_qos.get(rec.topic) or qos or DEFAULT_QOS)
        self.topics[cid] = Topic(rec.topic, type_name, qos, meta.get("topic_type_hash", ""))

    def message(self, rec):
        cid = self.channels.get(rec.channel_id)
        if cid is not None:  # else the channel record is lost: the topic has no name
            self.out.write(cid, rec.log_time, rec.data, rec.publish_time)

    def metadata(self, rec):
        if rec.name == MCAP_METADATA_NAME:
            self.custom.update(rec.metadata)
        self.out.add_metadata(rec.name, dict(rec.metadata))

    def chunk(self, rec, offset):
        """Copy the records of a chunk that passes its CRC; list it as dropped otherwise."""
        from mcap.stream_reader import breakup_chunk
        try:
            records = breakup_chunk(rec, validate_crc=True)
        except Exception as exc:  # noqa: BLE001 - any decoding failure drops the chunk
            length = _CHUNK_HEAD + len(rec.compression) + _CHUNK_DATA_LENGTH + len(rec.data)
            self.dropped.append(Damage(offset, length, rec.message_start_time,
                                       rec.message_end_time, (),
                                       f"{type(exc).__name__}: {exc}".strip()))
            return
        handlers = {"Message": self.message, "Schema": self.schema, "Channel": self.channel}
        for r in records:
            handler = handlers.get(type(r).__name__)
            if handler is not None:
                handler(r)

    def from_index(self, path, summary):
        """Copy a complete file chunk by chunk through its (sound) summary."""
        from mcap.reader import make_reader
        from mcap.records import Chunk
        from mcap.stream_reader import StreamReader
        for _, schema in sorted(summary.schemas.items()):
            self.schema(schema)
        for _, channel in sorted(summary.channels.items()):
            self.channel(channel)
        names = {c.id: c.topic for c in summary.channels.values()}
        with open(path, "rb") as f:
            try:
                for rec in make_reader(f).iter_metadata():
                    self.metadata(rec)
            except Exception:  # noqa: BLE001 - a damaged metadata record is left out
                pass
            for ci in summary.chunk_indexes:
                f.seek(ci.chunk_start_offset)
                n = len(self.dropped)
                try:
                    chunk = next(StreamReader(f, skip_magic=True, emit_chunks=True).records)
                    if not isinstance(chunk, Chunk):
                        raise ValueError("no chunk record at the indexed offset")
                except Exception as exc:  # noqa: BLE001 - the chunk's framing is damaged
                    self.dropped.append(Damage(ci.chunk_start_offset, ci.chunk_length,
                                               ci.message_start_time, ci.message_end_time, (),
                                               f"{type(exc).__name__}: {exc}"))
                else:
                    self.chunk(chunk, ci.chunk_start_offset)
                if len(self.dropped) > n:
                    topics = tuple(sorted(names.get(c, str(c)) for c in ci.message_index_offsets))
                    self.dropped[-1] = self.dropped[-1]._replace(length=ci.chunk_length,
                                                                 topics=topics)
        return "data section complete"

    def run(self, path):
        """Copy front to back until the first record that cannot be framed; a chunk that
        fails its CRC is dropped and the copy goes on. Returns why it stopped."""
        from mcap.records import Channel, Chunk, DataEnd, Footer, Message, Metadata, Schema
        from mcap.stream_reader import StreamReader
        handlers = {Message: self.message, Schema: self.schema, Channel: self.channel,
                    Metadata: self.metadata}
        with open(path, "rb") as f:
            try:
                for rec in StreamReader(f, emit_chunks=True).records:
                    if isinstance(rec, (DataEnd, Footer)):
                        return "data section complete"
                    if isinstance(rec, Chunk):
                        length = _CHUNK_HEAD + len(rec.compression) + _CHUNK_DATA_LENGTH \
                            + len(rec.data)
                        self.chunk(rec, f.tell() - length)
                        continue
                    handler = handlers.get(type(rec))
                    if handler is not None:
                        handler(rec)
            except Exception as exc:  # noqa: BLE001 - any decoding failure marks the cut
                return f"stopped at byte {f.tell()} of {os.path.getsize(path)}: " \
                       f"{type(exc).__name__} {exc}".strip()
        return "end of file"


def _complete(bag_dir, path, old_qos, old_custom):
    """A complete bag is left alone; only a missing metadata.yaml is rewritten."""
    data = info(bag_dir)
    counts = {t["name"]: t["count"] for t in data["topics"]}
    if not os.path.isfile(metadata_path(bag_dir)):
        topics = [Topic(t["name"], t["type"], tuple(old_qos.get(t["name"]) or DEFAULT_QOS),
                        type_description_hash(t["type"])) for t in data["topics"]]
        try:
            write_metadata(bag_dir, metadata_dict(os.path.basename(path), topics, counts,
                                                  data["start_ns"], data["end_ns"], old_custom))
        except OSError as exc:
            raise BagStorageError(metadata_path(bag_dir), exc) from None
    return RecoverResult(False, data["message_count"], counts, "", "file is complete")


def _old_metadata(bag_dir):
    try:
        return read_metadata(bag_dir)
    except BagError as exc:
        raise BagError(f"recover: {exc}; move it away and run recover again to rebuild it "
                       "from the MCAP file") from None


def _check_magic(path):
    with open(path, "rb") as f:
        head = f.read(len(MAGIC))
    if head != MAGIC:
        raise NotMcapError(f"recover: {path} is not an MCAP file (wrong magic bytes); "
                           "nothing was changed")


def _remove(path):
    with contextlib.suppress(FileNotFoundError):
        os.unlink(path)


def _damage(path):
    """``(summary, damage)`` of a complete file; ``(None, None)`` if it is not complete."""
    if not is_complete(path):
        return None, None
    summary, f = read_summary(path, verify=False)
    with f:
        return summary, find_damage(f, summary)


def recover(bag_dir: BagPath, compression: str = "zstd") -> RecoverResult:
    """Make a killed or damaged recording readable again; never destroys data.

    A killed recording (no summary) is read front to back with a stream reader
    until the first record that cannot be framed; a complete file whose CRCs or
    indexes do not match is read chunk by chunk through its summary. Chunks that
    fail their CRC are dropped and listed in :attr:`RecoverResult.dropped`;
    everything else goes into a new complete file under the original name; the
    original is kept as ``<name>.mcap.truncated`` (or ``.damaged``) and
    ``metadata.yaml`` is regenerated (keeping custom_data and QoS). A sound
    complete bag is left alone (only a missing metadata.yaml is rewritten).

    :raises BagStorageError: when the new file cannot be written (full disk);
        the bag is then as before.
    """
    bag_dir = os.path.abspath(os.fspath(bag_dir))
    if not os.path.isdir(bag_dir):
        raise BagError(f"recover: {bag_dir!r} is not a bag directory")
    try:
        with exclusive_lock(bag_dir):
            return _recover_locked(bag_dir, compression)
    except LockedError:
        raise BagError(f"recover: {bag_dir}: another recover is working on this bag; let it "
                       "finish (nothing was changed by this one)") from None


def _recover_locked(bag_dir, compression):
    old_meta = _old_metadata(bag_dir)
    path = mcap_path(bag_dir)
    _check_magic(path)
    old_custom = dict(old_meta.get("custom_data") or {})
    old_qos = offered_qos(old_meta)
    summary, damage = _damage(path)
    if summary is not None and not damage:
        return _complete(bag_dir, path, old_qos, old_custom)
    keep = path + (DAMAGED_SUFFIX if summary is not None else TRUNCATED_SUFFIX)
    if os.path.exists(keep):
        raise BagError(f"recover: {keep!r} already exists; move it away first "
                       "(it may hold the only copy of an earlier recording)")
    work = path + WORK_SUFFIX
    meta_work = metadata_path(bag_dir) + WORK_SUFFIX
    try:
        result = _rewrite(path, work, meta_work, compression, old_qos, old_custom,
                          summary if summary_is_sound(damage) else None)
        os.rename(path, keep)
        os.rename(work, path)
        os.replace(meta_work, metadata_path(bag_dir))
    except (OSError, BagStorageError) as exc:
        _remove(work)
        _remove(meta_work)
        if not os.path.exists(path) and os.path.exists(keep):
            os.rename(keep, path)
        code = exc.errno or 0
        text = os.strerror(code) if code else str(exc)
        raise BagStorageError(work, OSError(code, f"{text}; the bag is unchanged"),
                              "write the recovered copy") from None
    return result._replace(truncated_path=keep)


def _rewrite(path, work, meta_work, compression, old_qos, old_custom, summary):
    """Write the recovered copy of ``path`` to ``work`` and its metadata to ``meta_work``.

    ``summary``: a sound summary to copy through (damaged chunks), else stream order.
    """
    _remove(work)  # left by an earlier try that failed
    out = McapWriter(work, compression)
    copy = _Copy(out, old_qos)
    try:
        stopped = copy.from_index(path, summary) if summary is not None else copy.run(path)
    finally:
        out.close()
    custom = {**copy.custom, **old_custom}
    counts = {copy.topics[c].name: n for c, n in out.counts.items() if c in copy.topics}
    meta = metadata_dict(os.path.basename(path), list(copy.topics.values()), counts,
                         out.start_time, out.end_time, custom)
    with open(meta_work, "w", encoding="utf-8") as f:
        f.write(dump_yaml(meta))
    return RecoverResult(True, out.message_count, counts, "", stopped, tuple(copy.dropped))
