# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The nodes' statuses recorded on ``/diagnostics`` (:func:`node_statuses`), for the summary.

Every vehicle's recorder records every status on ``/diagnostics`` (the topic is
shared by all vehicles); the report keeps those whose ``hardware_id`` is the
bag's namespace (the vehicle it reports on). Per node: the level and message of
its last status, the worst level it reported and when it first did (log time =
sim time), and how many statuses the bag holds. A bag without the topic (the
offline runner's, or one recorded before it was a DiagnosticArray) gives none.
"""

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from halfev_ros.io import bag
from halfev_ros.io import diagnostics as D

if TYPE_CHECKING:
    from halfev_ros.tools.report.log import Log

ARRAY_TYPE = "diagnostic_msgs/msg/DiagnosticArray"


def node_statuses(log: "Log") -> list[dict[str, Any]]:
    """``[{node, level, message, worst_level, worst_since_s, worst_message, statuses}]`` of
    the bag's vehicle's nodes, in node order (levels as OK / WARN / ERROR / STALE)."""
    topic = D.TOPIC
    if bag.topic_types(log.path).get(topic) != ARRAY_TYPE:
        return []
    hardware = D.hardware_id(log.topics.namespace)
    nodes: dict[str, dict[str, Any]] = {}
    for _, _, t_ns, msg in bag.read_messages(log.path, [topic]):
        for st in msg.status:
            node = D.node_of(st.name)
            if node is None or st.hardware_id != hardware:
                continue
            level = min(st.level[0] if isinstance(st.level, bytes) else int(st.level), D.STALE)
            entry = nodes.setdefault(node, {"node": node, "worst": -1, "statuses": 0})
            entry["statuses"] += 1
            entry["level"], entry["message"] = level, st.message
            if level > entry["worst"]:
                entry["worst"], entry["worst_since_s"] = level, t_ns / 1e9
                entry["worst_message"] = st.message
    return [{"node": e["node"], "level": D.LEVEL_NAMES[e["level"]], "message": e["message"],
             "worst_level": D.LEVEL_NAMES[e["worst"]], "worst_since_s": e["worst_since_s"],
             "worst_message": e["worst_message"], "statuses": e["statuses"]}
            for _, e in sorted(nodes.items())]


def format_statuses(statuses: Sequence[dict[str, Any]]) -> list[str]:
    """Text lines for the nodes that reported anything but OK (empty when all were OK)."""
    lines = []
    for s in statuses:
        if s["worst_level"] == "OK":
            continue
        lines.append(f"  {s['node']}: {s['worst_level']} from {s['worst_since_s']:.3f} s: "
                     f"{s['worst_message']}"
                     + (f" (last: {s['level']}: {s['message']})"
                        if s["message"] != s["worst_message"] else ""))
    return (["diagnostics (nodes not OK on /diagnostics):"] + lines) if lines else []
