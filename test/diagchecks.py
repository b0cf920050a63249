# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Reading the recorded ``/diagnostics`` and ``faults`` (diagnostic_msgs/DiagnosticArray)
with rosbags, a reader that shares no code with this package, for the tests."""

from pathlib import Path


def rosbags_statuses(path, topic):
    """``[(log_time_ns, header stamp ns, status)]`` of every status on ``topic`` of the bag
    at ``path``, decoded by rosbags' AnyReader with its ROS 2 Kilted typestore; each status
    has ``level`` (int), ``name``, ``message``, ``hardware_id`` and ``values`` ({key: value},
    the key-values in order)."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore
    out = []
    with AnyReader([Path(path)], default_typestore=get_typestore(Stores.ROS2_KILTED)) as reader:
        conns = [c for c in reader.connections if c.topic == topic]
        assert conns, f"{path}: no {topic} topic"
        assert {c.msgtype for c in conns} == {"diagnostic_msgs/msg/DiagnosticArray"}
        for c, t, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, c.msgtype)
            stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            for st in msg.status:
                out.append((t, stamp, Status(int(st.level), st.name, st.message,
                                             st.hardware_id,
                                             {kv.key: kv.value for kv in st.values})))
    return out


class Status:
    __slots__ = ("level", "name", "message", "hardware_id", "values")

    def __init__(self, level, name, message, hardware_id, values):
        self.level, self.name, self.message = level, name, message
        self.hardware_id, self.values = hardware_id, values

    def __repr__(self):
        return f"Status({self.level}, {self.name!r}, {self.message!r}, {self.hardware_id!r})"


def last_status(statuses, name):
    """The last of ``statuses`` (from :func:`rosbags_statuses`) named ``name``."""
    mine = [st for _, _, st in statuses if st.name == name]
    assert mine, f"no status named {name!r} in {sorted({st.name for _, _, st in statuses})}"
    return mine[-1]
