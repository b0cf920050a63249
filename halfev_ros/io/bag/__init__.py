# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""rosbag2-compatible MCAP bags: writing, reading, inspection and crash recovery.

A bag is a directory holding ``metadata.yaml`` (rosbag2 format version 9) and
one MCAP file ``<dir name>_0.mcap`` with the ``ros2`` profile: schemas in
``ros2msg`` encoding carrying the full concatenated message definition, CDR
messages, channel metadata ``offered_qos_profiles`` and ``topic_type_hash``,
exactly as ``ros2 bag record -s mcap`` writes them, so ``ros2 bag``, Foxglove,
``rosbags`` and ``mcap_ros2`` all read these bags.

The package imports no ROS middleware: the offline runner writes bags with it
and analysis machines read bags with it. Its parts:

``writer``    :class:`BagWriter` (and the MCAP file writer under it)
``reader``    storage file, summary, raw and decoded messages, scenario, ``info``, ``scan``
``arrays``    :func:`read_arrays`: all messages of a numeric topic at once, with numpy
``metadata``  ``metadata.yaml``, offered QoS profiles, custom_data keys
``msgdefs``   message definitions and type hashes
``integrity`` CRC and index checks of complete files (:class:`BagCorruptError`)
``recover``   :func:`recover` for killed or damaged recordings
``export``    CSV export
``events``    run-time parameter changes (``/parameter_events``) of a graph bag

The names below are the package's public API (``from halfev_ros.io import bag;
bag.BagWriter``). All times are integer nanoseconds (log time = sim time for
halfev bags).
"""

from halfev_ros.io.bag.arrays import ARRAY_TYPES, TopicArrays, read_arrays
from halfev_ros.io.bag.base import (
    COMPRESSIONS,
    DEFAULT_CHUNK_INTERVAL,
    DEFAULT_CHUNK_SIZE,
    MAGIC,
    BagError,
    BagIncompleteError,
    BagStorageError,
    NotMcapError,
)
from halfev_ros.io.bag.events import PARAMETER_EVENTS, format_parameter_changes, parameter_changes
from halfev_ros.io.bag.export import csv_columns, export_csv
from halfev_ros.io.bag.integrity import BagCorruptError, Damage
from halfev_ros.io.bag.metadata import (
    DEFAULT_QOS,
    MCAP_METADATA_NAME,
    SCENARIO_NAME_KEY,
    SCENARIO_TEXT_KEY,
    qos_profile,
    read_metadata,
)
from halfev_ros.io.bag.msgdefs import message_definition, type_description_hash
from halfev_ros.io.bag.reader import (
    RecordedScenario,
    custom_data,
    format_info,
    info,
    mcap_path,
    read_messages,
    read_raw,
    read_scenario,
    read_summary,
    scan,
    topic_types,
)
from halfev_ros.io.bag.recover import RecoverResult, recover
from halfev_ros.io.bag.writer import BagWriter

__all__ = [
    "ARRAY_TYPES", "BagCorruptError", "BagError", "BagIncompleteError", "BagStorageError",
    "BagWriter", "COMPRESSIONS", "DEFAULT_CHUNK_INTERVAL", "DEFAULT_CHUNK_SIZE", "DEFAULT_QOS",
    "Damage", "MAGIC", "MCAP_METADATA_NAME", "NotMcapError", "PARAMETER_EVENTS",
    "RecordedScenario",
    "RecoverResult", "SCENARIO_NAME_KEY", "SCENARIO_TEXT_KEY", "TopicArrays", "csv_columns",
    "custom_data", "export_csv", "format_info", "format_parameter_changes", "info",
    "mcap_path", "message_definition", "parameter_changes",
    "qos_profile", "read_arrays", "read_messages", "read_metadata", "read_raw",
    "read_scenario", "read_summary", "recover", "scan", "topic_types", "type_description_hash",
]
