# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Run-time parameter changes in a recorded graph bag: its ``/parameter_events``.

The recorder records the ``rcl_interfaces/msg/ParameterEvent`` messages of its
vehicle's nodes (those directly in its namespace) at the latest ``/clock`` time,
the rule of every event topic. An event lists the parameters a node declared
(``new_parameters``), changed (``changed_parameters``) or removed; a change at run
time (``ros2 param set /speed_pi kp 30.0``) is one ``changed_parameters`` entry. The
offline runner's bags have no such topic (no nodes run there).
"""

from collections.abc import Mapping, Sequence
from typing import Any

from halfev_ros.io.bag.base import BagPath
from halfev_ros.io.bag.reader import read_messages, topic_types

PARAMETER_EVENTS = "/parameter_events"
EVENT_TYPE = "rcl_interfaces/msg/ParameterEvent"

# rcl_interfaces/msg/ParameterType: the ParameterValue field holding each type's value.
_VALUE_FIELDS = {1: "bool_value", 2: "integer_value", 3: "double_value", 4: "string_value",
                 5: "byte_array_value", 6: "bool_array_value", 7: "integer_array_value",
                 8: "double_array_value", 9: "string_array_value"}


def parameter_value(value: Any) -> Any:   # a decoded message of any field type
    """The Python value of a decoded rcl_interfaces/msg/ParameterValue (None: not set)."""
    field = _VALUE_FIELDS.get(int(value.type))
    if field is None:
        return None
    got = getattr(value, field)
    return list(got) if field.endswith("_array_value") else got


def parameter_changes(bag_dir: BagPath) -> list[dict[str, Any]]:
    """``[{"t": log time s, "stamp": event stamp s, "node", "name", "value"}]``: every
    changed parameter in the bag's ``/parameter_events``, in log-time order (empty when the
    bag has no such topic)."""
    if PARAMETER_EVENTS not in topic_types(bag_dir):
        return []
    rows = []
    for _, _, log_ns, msg in read_messages(bag_dir, topics=[PARAMETER_EVENTS]):
        stamp = msg.stamp.sec + msg.stamp.nanosec * 1e-9
        for p in msg.changed_parameters:
            rows.append({"t": log_ns * 1e-9, "stamp": stamp, "node": msg.node, "name": p.name,
                         "value": parameter_value(p.value)})
    return rows


def format_parameter_changes(rows: Sequence[Mapping[str, Any]]) -> str:
    """A text table of :func:`parameter_changes` rows: sim time, node, parameter, new value."""
    if not rows:
        return "no run-time parameter changes recorded"
    head = ("sim time [s]", "node", "parameter", "new value")
    body = [(f"{r['t']:.6f}", r["node"], r["name"], repr(r["value"])) for r in rows]
    widths = [max(len(row[i]) for row in [head] + body) for i in range(4)]
    lines = ["  ".join(c.ljust(w) for c, w in zip(row, widths, strict=False)).rstrip()
             for row in [head] + body]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)
