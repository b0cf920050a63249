# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""rosbag2's ``metadata.yaml`` (format version 9), offered QoS profiles and custom_data keys."""

import copy
import os
from collections.abc import Iterable, Mapping, Sequence
from typing import Any, NamedTuple

import yaml

from halfev_ros.config.yamlsafe import load_yaml
from halfev_ros.io.bag.base import BagError

# custom_data keys written by the recorder and the offline runner.
SCENARIO_NAME_KEY = "halfev.scenario"
SCENARIO_TEXT_KEY = "halfev.scenario_yaml"
# Name of the MCAP metadata record that mirrors custom_data inside the log, so
# that a bag whose metadata.yaml is lost can still be recovered with it.
MCAP_METADATA_NAME = "halfev"
# MCAP metadata record the recorder writes as it closes the bag: per topic, the messages
# received, written and (tick topics, by the producer's sequence numbers) published, as
# JSON objects; a bag without it was not closed by its recorder.
RECORDING_METADATA_NAME = "halfev.recording"

METADATA_FILE = "metadata.yaml"
# The ROS 2 distribution of the rclpy and message wheels this package runs on
# (requirements.txt); ROS_DISTRO, when set, wins, as in rosbag2's SequentialWriter.
ROS_DISTRO = "kilted"
# rosbag2's own compression (rosbag2_compression): none. Chunk compression (zstd, lz4) is
# inside the MCAP file, as rosbag2 writes it with a storage preset (``ros2 bag record -s
# mcap --storage-preset-profile zstd_fast``) or a storage config (``compression: Zstd``):
# its SequentialWriter then leaves compression_format and compression_mode empty
# (rosbag2_storage/bag_metadata.hpp: empty strings by default; only
# SequentialCompressionWriter::init_metadata sets them). A rosbag2 reader with a non-empty
# compression_format opens the bag with SequentialCompressionReader
# (rosbag2_transport/reader_writer_factory.cpp), which would decompress the .mcap file
# (mode FILE) or every message (mode MESSAGE; the MCAP plugin refuses that mode) a second
# time on top of the chunk decompression the MCAP reader already does.
COMPRESSION_FORMAT = ""
COMPRESSION_MODE = ""
_INFINITE = {"sec": 9223372036, "nsec": 854775807}


def qos_profile(reliability: str = "reliable", history: str = "keep_all", depth: int = 0,
                durability: str = "volatile") -> dict[str, Any]:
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


class Topic(NamedTuple):
    """One topic of a bag as metadata.yaml describes it."""
    name: str
    type: str
    qos: tuple
    type_hash: str


def metadata_dict(file_name: str, topics: Sequence[Topic], counts: Mapping[str, int],
                  start: int | None, end: int | None,
                  custom_data: Mapping[str, object] | None) -> dict[str, Any]:
    """``metadata.yaml`` content (rosbag2 version 9) for one storage file.

    :param topics: :class:`Topic` entries; ``counts`` maps their names to message counts.
    :param start: first log time, ns; ``end`` the last one, ns.
    """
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
        # MCAP chunk compression is internal to the storage file (see COMPRESSION_FORMAT)
        "compression_format": COMPRESSION_FORMAT,
        "compression_mode": COMPRESSION_MODE,
        "relative_file_paths": [file_name],
        "files": [{"path": file_name, "starting_time": {"nanoseconds_since_epoch": start},
                   "duration": {"nanoseconds": duration}, "message_count": total}],
        "custom_data": {str(k): str(v) for k, v in (custom_data or {}).items()},
        "ros_distro": os.environ.get("ROS_DISTRO") or ROS_DISTRO,
    }
    return {"rosbag2_bagfile_information": info}


class _PlainDumper(yaml.SafeDumper):
    """SafeDumper without anchors/aliases: rosbag2's yaml-cpp expects plain repeated maps."""

    def ignore_aliases(self, data):
        return True


def dump_yaml(data: object) -> str:
    """YAML text as rosbag2 reads it: block style, keys in order, no aliases."""
    return yaml.dump(data, Dumper=_PlainDumper, sort_keys=False, default_flow_style=False,
                     allow_unicode=True, width=1 << 20)


def qos_yaml(qos: Iterable[Mapping[str, Any]]) -> str:
    """The ``offered_qos_profiles`` channel metadata string of a list of QoS profiles."""
    return dump_yaml([dict(q) for q in qos])


def metadata_path(bag_dir: str | os.PathLike[str]) -> str:
    return os.path.join(bag_dir, METADATA_FILE)


def write_metadata(bag_dir: str | os.PathLike[str], data: object) -> None:
    """Replace ``metadata.yaml`` atomically: a reader never sees half a file."""
    path = metadata_path(bag_dir)
    tmp = path + ".tmp"
    try:
        with open(tmp, "w", encoding="utf-8") as f:
            f.write(dump_yaml(data))
        os.replace(tmp, path)
    except OSError:
        if os.path.exists(tmp):
            os.unlink(tmp)  # a full disk must not leave half a file behind
        raise


# real path of a metadata.yaml -> (its bytes, its checked map): a report reads it some 40
# times, and parsing the params YAML it embeds costs tens of ms each time
_PARSED: dict[str, tuple[bytes, dict[str, Any]]] = {}


def _file_bytes(path: str) -> bytes | None:
    try:
        with open(path, "rb") as f:
            return f.read()
    except OSError:
        return None   # the reading below reports it


def read_metadata(bag_dir: str | os.PathLike[str]) -> dict[str, Any]:
    """The ``rosbag2_bagfile_information`` map of ``metadata.yaml`` (``{}`` if missing).

    A file is parsed once per process while its bytes stay the same; each call returns
    a map of its own.
    """
    path = metadata_path(os.fspath(bag_dir))
    if not os.path.isfile(path):
        return {}
    key = os.path.realpath(path)
    raw = _file_bytes(path)
    known = _PARSED.get(key)
    if raw is not None and known is not None and known[0] == raw:
        return copy.deepcopy(known[1])
    info = _parse_metadata(path)
    if raw is not None and _file_bytes(path) == raw:   # not replaced while being parsed
        _PARSED[key] = (raw, copy.deepcopy(info))
    return info


def _parse_metadata(path: str) -> dict[str, Any]:
    """The checked ``rosbag2_bagfile_information`` map of the file at ``path``."""
    try:
        with open(path, encoding="utf-8") as f:
            data = load_yaml(f) or {}
    except yaml.YAMLError as exc:
        raise BagError(f"{path}: not valid YAML ({exc})".replace("\n", " ")) from None
    except UnicodeDecodeError:
        raise BagError(f"{path}: not a UTF-8 text file (expected rosbag2 metadata YAML)") from None
    info = data.get("rosbag2_bagfile_information") or {} if isinstance(data, dict) else None
    if not isinstance(info, dict):
        raise BagError(f"{path}: not rosbag2 metadata (expected a mapping "
                       "'rosbag2_bagfile_information')")
    _check_shape(path, info)
    return info


# metadata.yaml entries halfev reads, with the YAML type each must have.
_SHAPE = {"relative_file_paths": list, "topics_with_message_count": list, "custom_data": dict}


def _check_shape(path, info):
    for key, kind in _SHAPE.items():
        value = info.get(key)
        if value is not None and not isinstance(value, kind):
            raise BagError(f"{path}: '{key}' must be a {kind.__name__}, got "
                           f"{type(value).__name__}")
    for entry in info.get("topics_with_message_count") or []:
        if not isinstance(entry, dict) or not isinstance(entry.get("topic_metadata", {}), dict):
            raise BagError(f"{path}: 'topics_with_message_count' entries must be mappings "
                           "with 'topic_metadata'")
    for name in info.get("relative_file_paths") or []:
        if not isinstance(name, str):
            raise BagError(f"{path}: 'relative_file_paths' must list file names, got {name!r}")


def offered_qos(meta: Mapping[str, Any]) -> dict[str, Any]:
    """``{topic: offered_qos_profiles}`` of a metadata map, for the topics that list any."""
    out = {}
    for entry in meta.get("topics_with_message_count") or []:
        tm = entry.get("topic_metadata", {})
        if tm.get("offered_qos_profiles"):
            out[tm.get("name")] = tm["offered_qos_profiles"]
    return out
