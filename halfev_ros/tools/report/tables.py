# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""CSV export of bag topics for ``halfev-report --csv`` (:func:`write_csv`)."""

import math
import os
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from halfev_ros.io import bag
from halfev_ros.io.atomic import atomic_path
from halfev_ros.tools.report.common import Progress, ReportError, Window, step_of

if TYPE_CHECKING:
    from halfev_ros.tools.report.log import Log

ODOMETRY_FIELDS = ("position.x", "position.y", "position.z", "orientation.x", "orientation.y",
                   "orientation.z", "orientation.w", "linear.x", "linear.y", "linear.z",
                   "angular.x", "angular.y", "angular.z")
DECODED_TYPES = ("sensor_msgs/msg/JointState", "sensor_msgs/msg/BatteryState",
                 "nav_msgs/msg/Odometry")


def _odometry_values(msg: Any) -> list[float]:
    """The values of :data:`ODOMETRY_FIELDS` (pose in the odom frame, twist in the child's)."""
    p, q = msg.pose.pose.position, msg.pose.pose.orientation
    lin, ang = msg.twist.twist.linear, msg.twist.twist.angular
    return [p.x, p.y, p.z, q.x, q.y, q.z, q.w, lin.x, lin.y, lin.z, ang.x, ang.y, ang.z]


def _decoded_table(path, topic, type_name):
    """``(time_ns, header, values)`` of a JointState, BatteryState or Odometry topic."""
    times, rows, header = [], [], None
    for _, _, t, msg in bag.read_messages(path, [topic]):
        if type_name == "nav_msgs/msg/Odometry":
            cols = [f"{topic}.{field}" for field in ODOMETRY_FIELDS]
            values = _odometry_values(msg)
        elif type_name == "sensor_msgs/msg/JointState":
            names = list(msg.name)
            cols = [f"{topic}.{field}.{joint}" for field in ("position", "velocity", "effort")
                    for joint in names]
            values = []
            for field in ("position", "velocity", "effort"):
                data = list(getattr(msg, field))
                values += data if len(data) == len(names) else [math.nan] * len(names)
        else:
            # current as the message defines it: negative while the motor draws power
            cols = [f"{topic}.voltage", f"{topic}.current", f"{topic}.power_supply_status"]
            values = [msg.voltage, msg.current, msg.power_supply_status]
        if header is None:
            header = cols
        elif cols != header:
            raise ReportError(f"--csv {topic}: messages have different joints; cannot tabulate")
        times.append(t)
        rows.append(values)
    return (np.asarray(times, dtype=np.int64), header or [],
            np.asarray(rows, dtype=np.float64).reshape(len(times), len(header or [])))


def csv_file_name(topic: str, namespace: str | None) -> str:
    """``phase_currents.csv`` for ``/car1/phase_currents`` (namespace dropped), ``clock.csv``."""
    base = topic
    if namespace and topic.startswith(namespace.rstrip("/") + "/"):
        base = topic[len(namespace.rstrip("/")) + 1:]
    return base.strip("/").replace("/", "_") + ".csv"


def write_csv(log: "Log", names: Sequence[str], out_dir: str, window: Window | None = None,
              progress: Progress | None = None) -> list[tuple[str, int]]:
    """Write one CSV per topic of ``names``; returns ``[(path, rows)]``."""
    step = step_of(progress)
    written = []
    for name in names:
        topic = log.topics.find(name)
        if topic is None:
            raise ReportError(f"--csv: topic {name!r} is not in the bag; its topics: "
                              f"{', '.join(sorted(log.topics.types))}")
        type_name = log.topics.types[topic]
        if type_name in bag.ARRAY_TYPES:
            a = bag.read_arrays(log.path, topic)
            t_ns, header = a.time_ns, bag.csv_columns(topic, a)
            values = np.asarray(a.data, dtype=np.float64).reshape(t_ns.size, -1)
        elif type_name in DECODED_TYPES:
            t_ns, header, values = _decoded_table(log.path, topic, type_name)
        else:
            raise ReportError(f"--csv: topic {topic!r} has type {type_name}; supported: "
                              f"{', '.join(bag.ARRAY_TYPES + DECODED_TYPES)}")
        if window is not None:
            m = (t_ns >= round(window[0] * 1e9)) & (t_ns <= round(window[1] * 1e9))
            t_ns, values = t_ns[m], values[m]
        path = os.path.join(out_dir, csv_file_name(topic, log.topics.namespace))
        table = (np.column_stack([t_ns / 1e9, values]) if t_ns.size
                 else np.zeros((0, 1 + len(header))))
        with atomic_path(path) as tmp:
            np.savetxt(tmp, table, delimiter=",", header=",".join(["time"] + header),
                       comments="", fmt=["%.9f"] + ["%.17g"] * len(header))
        written.append((path, int(t_ns.size)))
        step(f"wrote {os.path.basename(path)}")
    return written
