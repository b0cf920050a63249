# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""rosbag2-compatible MCAP bags: writing, reading, inspection and crash recovery.

A bag is a directory with ``metadata.yaml`` (rosbag2 version 9) and one MCAP file
``<dir name>_0.mcap`` (``ros2`` profile, ``ros2msg`` schemas, CDR messages), as
``ros2 bag record -s mcap`` writes it. No ROS middleware is imported. The names below
are the public API (``bag.BagWriter``); all times are integer nanoseconds (log time =
sim time for halfev bags). The layout and the modules: docs/bags.md.
"""

from halfev_ros.io.bag.arrays import ARRAY_TYPES, TopicArrays, arrays_of, read_arrays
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
    RECORDING_METADATA_NAME,
    SCENARIO_NAME_KEY,
    SCENARIO_TEXT_KEY,
    qos_profile,
    read_metadata,
)
from halfev_ros.io.bag.msgdefs import message_definition, type_description_hash
from halfev_ros.io.bag.payloads import Payloads, read_payloads, timed_messages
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
    recording_counts,
    scan,
    sim_run_without_bag,
    topic_types,
)
from halfev_ros.io.bag.recover import RecoverResult, recover
from halfev_ros.io.bag.writer import BagWriter

__all__ = [
    "ARRAY_TYPES", "BagCorruptError", "BagError", "BagIncompleteError", "BagStorageError",
    "BagWriter", "COMPRESSIONS", "DEFAULT_CHUNK_INTERVAL", "DEFAULT_CHUNK_SIZE", "DEFAULT_QOS",
    "Damage", "MAGIC", "MCAP_METADATA_NAME", "NotMcapError", "PARAMETER_EVENTS", "Payloads",
    "RECORDING_METADATA_NAME", "RecordedScenario",
    "RecoverResult", "SCENARIO_NAME_KEY", "SCENARIO_TEXT_KEY", "TopicArrays", "arrays_of",
    "csv_columns",
    "custom_data", "export_csv", "format_info", "format_parameter_changes", "info",
    "mcap_path", "message_definition", "parameter_changes",
    "qos_profile", "read_arrays", "read_messages", "read_metadata", "read_payloads", "read_raw",
    "read_scenario", "read_summary", "recording_counts", "recover", "scan", "sim_run_without_bag",
    "timed_messages",
    "topic_types", "type_description_hash",
]
