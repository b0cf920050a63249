# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The recorder's parameters: declared with descriptors, read and checked once at start."""

import re
from collections.abc import Mapping
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.node import Node

from halfev_ros.io import bag
from halfev_ros.nodes import run_end
from halfev_ros.nodes.recorder.stamping import LOG_TIMES

NAMES = ("output", "topics", "regex", "compression", "current_loop_rate", "speed_loop_rate",
         "start_time", "scenario_name", "scenario_text", "custom_data", "chunk_size",
         "chunk_interval", "writer_thread", "rescan_period", "backlog_warning", "log_time",
         "rate", "exit_on_run_end")


TICK_STAMPS = {"count": "tick count", "arrival": "arrival (paced)"}


def _range(lo, hi):
    return [FloatingPointRange(from_value=lo, to_value=hi, step=0.0)]


def _int_range(lo, hi):
    return [IntegerRange(from_value=lo, to_value=hi, step=0)]


def declare(node: Node) -> None:
    """Declare the recorder's parameters on ``node``."""
    def d(name, default, text, **kw):
        node.declare_parameter(name, default, ParameterDescriptor(description=text, **kw))

    d("output", "", "bag directory to create (required; must not exist or be empty)")
    d("topics", [""], "topics to record (relative names are under the node namespace); "
      "empty: every contract topic plus /clock, and the optional traction_ref once its "
      "publisher appears")
    d("regex", "", "also record every topic in the graph whose resolved name matches "
      "this Python regex (graph re-scanned every rescan_period)")
    d("compression", "zstd", "MCAP chunk compression: zstd, lz4 or none")
    d("current_loop_rate", 10000.0, "current loop rate, Hz (stamps current-loop tick topics)",
      floating_point_range=_range(1.0, 1e7))
    d("speed_loop_rate", 1000.0, "speed loop rate, Hz (stamps speed-loop tick topics)",
      floating_point_range=_range(1.0, 1e7))
    d("start_time", 0.0, "sim time of the first tick, s", floating_point_range=_range(0.0, 1e9))
    d("scenario_name", "", "scenario name stored in the bag's custom_data")
    d("scenario_text", "", "scenario + params YAML text stored in the bag's custom_data")
    d("custom_data", [""], "extra custom_data entries as key=value strings")
    d("chunk_size", bag.DEFAULT_CHUNK_SIZE, "close an MCAP chunk at this size, bytes",
      integer_range=_int_range(1024, 1 << 30))
    d("chunk_interval", bag.DEFAULT_CHUNK_INTERVAL,
      "close an MCAP chunk at least this often (log or wall time), s; bounds the loss "
      "of a killed recorder", floating_point_range=_range(0.001, 60.0))
    d("writer_thread", False, "write the file from a separate thread instead of the "
      "subscription callbacks")
    d("rescan_period", 1.0, "graph scan period for regex and not-yet-typed topics, s",
      floating_point_range=_range(0.01, 3600.0))
    d("log_time", "count", "log time of the tick topics: count (lockstep: the n-th message "
      "at start + n / loop rate) or arrival (paced: the sim time at arrival)")
    d("rate", 1.0, "log_time arrival: sim seconds per wall second of the run",
      floating_point_range=_range(1e-6, 1e6))
    d("exit_on_run_end", False, run_end.DESCRIPTION + " (the bag is closed)", read_only=True)
    d("backlog_warning", 50000, "warn when this many messages wait for the writer thread",
      integer_range=_int_range(1, 1 << 30))


def read(node: Node) -> dict[str, Any]:
    """The parameter values of ``node`` as a dict; raises ValueError for a bad value."""
    p = {n: node.get_parameter(n).value for n in NAMES}
    p["topics"] = [t for t in (p["topics"] or []) if t]
    p["custom_data"] = [t for t in (p["custom_data"] or []) if t]
    if not p["output"]:
        raise ValueError("parameter 'output' is required: the bag directory to create, "
                         "e.g. --ros-args -p output:=run1")
    if p["compression"] not in bag.COMPRESSIONS:
        raise ValueError(f"parameter 'compression' must be one of "
                         f"{', '.join(bag.COMPRESSIONS)}, got {p['compression']!r}")
    if p["log_time"] not in LOG_TIMES:
        raise ValueError(f"parameter 'log_time' must be count or arrival, got {p['log_time']!r}")
    if p["regex"]:
        try:
            re.compile(p["regex"])
        except re.error as exc:
            raise ValueError(f"parameter 'regex' is not a valid regex: {exc}") from None
    return p


def custom_data(p: Mapping[str, Any], namespace: str) -> dict[str, str]:
    """The bag's ``custom_data``: rates, start time, namespace, scenario and the user's items."""
    custom = {
        "halfev.current_loop_rate": repr(p["current_loop_rate"]),
        "halfev.speed_loop_rate": repr(p["speed_loop_rate"]),
        "halfev.start_time": repr(p["start_time"]),
        "halfev.namespace": namespace,
        "halfev.log_time": (f"sim time: tick topics by {TICK_STAMPS[p['log_time']]}, /clock by "
                            "its time, others by latest /clock"),
    }
    if p["scenario_name"]:
        custom[bag.SCENARIO_NAME_KEY] = p["scenario_name"]
    if p["scenario_text"]:
        custom[bag.SCENARIO_TEXT_KEY] = p["scenario_text"]
    for item in p["custom_data"]:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise ValueError(
                f"parameter 'custom_data': expected 'key=value' items, got {item!r}")
        custom[key] = value
    return custom
