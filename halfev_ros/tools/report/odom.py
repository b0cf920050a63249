# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The ``odom`` topic (nav_msgs/Odometry) as arrays for the report (:func:`read_odometry`)."""

import os
from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from halfev_ros.io import bag
from halfev_ros.io.cdr.columns import odometry_columns
from halfev_ros.io.cdr.message import odometry_from_bytes

if TYPE_CHECKING:
    from halfev_ros.tools.report.source import Topics


class Odometry(NamedTuple):
    """``odom`` over the log: ``t`` log time [s], ``x`` pose.position.x [m] (distance along
    the road from the start), ``v`` twist.linear.x [m/s]; the frame ids of the first message."""
    topic: str
    t: np.ndarray
    x: np.ndarray
    v: np.ndarray
    frame_id: str
    child_frame_id: str

    def distance(self) -> float:
        """Distance travelled over the log [m]: the last position less the first."""
        return float(self.x[-1] - self.x[0])


def _general_rows(path: str | os.PathLike[str], topic: str) -> list[tuple[Any, ...]]:
    """The same fields through the general decoder (another writer's byte order)."""
    rows = []
    for _, _, t_ns, m in bag.read_messages(path, [topic]):
        rows.append((t_ns, m.header.frame_id, m.child_frame_id, m.pose.pose.position.x,
                     m.twist.twist.linear.x))
    return rows


def _one_at_a_time(path: str | os.PathLike[str], topic: str,
                   p: bag.Payloads) -> list[tuple[Any, ...]]:
    """``(t_ns, frame_id, child_frame_id, x, v)`` per message, decoded one at a time (frame
    ids that change, messages the indexes do not list, another writer's byte order)."""
    rows: list[tuple[Any, ...]] = []
    for t_ns, data in bag.timed_messages(path, topic, p):
        fields = odometry_from_bytes(data)
        if fields is None:
            return _general_rows(path, topic)
        rows.append((t_ns,) + fields[1:])
    return rows


def read_odometry(path: str | os.PathLike[str], topics: "Topics",
                  step: Callable[[str], None],
                  data: Mapping[str, bag.Payloads] | None = None) -> Odometry | None:
    """:class:`Odometry` of the bag's ``odom`` topic, or None when it has none (bags written
    before the topic existed) or it is empty. ``topics``: :class:`~.source.Topics`;
    ``data``: the topic's messages when already read (:func:`~halfev_ros.io.bag.read_payloads`)."""
    topic = topics.find("odom")
    if topic is None:
        return None
    step(f"reading {topic}")
    p = data[topic] if data is not None else bag.read_payloads(path, [topic])[topic]
    cols = odometry_columns(p.rows) if p.complete and p.rows is not None else None
    if cols is not None:
        frame, child, x, v = cols
        return Odometry(topic, p.time_ns / 1e9, x, v, frame, child)
    rows = _one_at_a_time(path, topic, p)
    if not rows:
        return None
    times, frames, children, xs, vs = zip(*rows, strict=False)
    return Odometry(topic, np.asarray(times, dtype=np.int64) / 1e9, np.asarray(xs, dtype=float),
                    np.asarray(vs, dtype=float), frames[0], children[0])
