"""Crash recovery: a killed recording made into a complete bag, never destroying data."""

import os
from typing import NamedTuple

import yaml

from halfev_ros.io.bag.base import BagError
from halfev_ros.io.bag.metadata import (
    DEFAULT_QOS, MCAP_METADATA_NAME, Topic, metadata_dict, metadata_path, offered_qos,
    read_metadata, write_metadata)
from halfev_ros.io.bag.msgdefs import type_description_hash
from halfev_ros.io.bag.reader import info, is_complete, mcap_path
from halfev_ros.io.bag.writer import McapWriter


class RecoverResult(NamedTuple):
    """Outcome of :func:`recover`."""
    recovered: bool          # a new storage file was written
    message_count: int       # messages in the (new) storage file
    counts: dict             # per topic
    truncated_path: str      # where the original file was kept ("" if untouched)
    stopped: str             # why reading the original stopped


class _Copy:
    """Records of a cut MCAP file copied into a new one, in stream order."""

    def __init__(self, out, old_qos):
        self.out = out
        self.old_qos = old_qos
        self.schemas = {}    # old schema id -> (new id, type name)
        self.channels = {}   # old channel id -> new channel id
        self.topics = {}     # new channel id -> Topic
        self.custom = {}     # the halfev metadata record

    def schema(self, rec):
        self.schemas[rec.id] = (self.out.add_schema(rec.name, rec.encoding, rec.data), rec.name)

    def channel(self, rec):
        if rec.id in self.channels or rec.schema_id not in self.schemas:
            return
        sid, type_name = self.schemas[rec.schema_id]
        meta = dict(rec.metadata)
        cid = self.channels[rec.id] = self.out.add_channel(rec.topic, sid, rec.message_encoding,
                                                           meta)
        try:
            qos = yaml.safe_load(meta.get("offered_qos_profiles", "")) or None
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

    def run(self, path):
        """Copy until the first record that cannot be read; returns why it stopped."""
        from mcap.records import Channel, DataEnd, Footer, Message, Metadata, Schema
        from mcap.stream_reader import StreamReader
        handlers = {Message: self.message, Schema: self.schema, Channel: self.channel,
                    Metadata: self.metadata}
        with open(path, "rb") as f:
            try:
                for rec in StreamReader(f).records:
                    if isinstance(rec, (DataEnd, Footer)):
                        return "data section complete"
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
        write_metadata(bag_dir, metadata_dict(os.path.basename(path), topics, counts,
                                              data["start_ns"], data["end_ns"], old_custom))
    return RecoverResult(False, data["message_count"], counts, "", "file is complete")


def recover(bag_dir, compression="zstd"):
    """Make a killed recording readable again; never destroys data.

    The MCAP file is read front to back with a stream reader (no index needed)
    until the first incomplete record; everything read is written to a new,
    complete MCAP file under the original name, the original is kept as
    ``<name>.mcap.truncated``, and ``metadata.yaml`` is regenerated (keeping its
    custom_data and QoS). A bag that is already complete is left alone (only a
    missing metadata.yaml is rewritten).
    """
    bag_dir = os.path.abspath(os.fspath(bag_dir))
    if not os.path.isdir(bag_dir):
        raise BagError(f"recover: {bag_dir!r} is not a bag directory")
    path = mcap_path(bag_dir)
    old_meta = read_metadata(bag_dir)
    old_custom = dict(old_meta.get("custom_data") or {})
    old_qos = offered_qos(old_meta)
    if is_complete(path):
        return _complete(bag_dir, path, old_qos, old_custom)

    truncated = path + ".truncated"
    if os.path.exists(truncated):
        raise BagError(f"recover: {truncated!r} already exists; move it away first "
                       "(it may hold the only copy of an earlier recording)")
    os.rename(path, truncated)
    out = McapWriter(path, compression)
    copy = _Copy(out, old_qos)
    try:
        stopped = copy.run(truncated)
    finally:
        out.close()
    custom = {**copy.custom, **old_custom}
    counts = {copy.topics[c].name: n for c, n in out.counts.items() if c in copy.topics}
    write_metadata(bag_dir, metadata_dict(os.path.basename(path), list(copy.topics.values()),
                                          counts, out.start_time, out.end_time, custom))
    return RecoverResult(True, out.message_count, counts, truncated, stopped)
