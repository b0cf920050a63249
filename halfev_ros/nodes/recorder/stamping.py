# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Log times of the recorded messages: the per-topic subscription callbacks.

The contract's topics carry no header stamp, so the recorder stamps them in sim time:
lockstep (``log_time: count``) the n-th message of a tick topic at ``start + n / rate``;
paced (``log_time: arrival``) at its arrival, from the latest ``/clock`` and the wall time
since, never earlier than the topic's previous message. ``/clock`` at its own time, any
other topic at the latest ``/clock``. Each callback counts the message and hands
``(channel, log time, bytes)`` to the writer, unless the recorder is closed.

Details: docs/nodes.md.
"""

import time
from collections.abc import Callable
from typing import Any

from halfev_ros.io.cdr.message import clock_time_ns

NS_PER_S = 1_000_000_000
Write = Callable[[int, int, bytes], None]   # write(channel id, log time [ns], bytes)


LOG_TIMES = ("count", "arrival")
CLOCK_BYTES = 12   # a serialized rosgraph_msgs/msg/Clock: encapsulation, sec, nanosec


class TopicStats:
    """One recorded topic: name, type, bag channel id, messages received and lost."""
    __slots__ = ("name", "type", "cid", "received", "lost", "last_ns", "skipped")

    def __init__(self, name: str, type_name: str, cid: int) -> None:
        self.name, self.type, self.cid = name, type_name, cid
        self.received = 0
        self.lost = 0
        self.last_ns = 0
        self.skipped = 0   # taken but not for this bag (parameter events of other nodes)


class SimClock:
    """The latest ``/clock`` time [ns] received (``start_ns`` before the first one) and the
    monotonic wall time [ns] it arrived (None before the first one)."""
    __slots__ = ("ns", "wall_ns")

    def __init__(self, start_ns: int) -> None:
        self.ns = start_ns
        self.wall_ns: int | None = None


class DropCounts:
    """What the recorder's producer pins drop, by kind and topic (``foreign``, ``lost``)."""

    def __init__(self, logger: Any) -> None:
        self.logger = logger
        self.by_kind: dict[str, dict[str, int]] = {}

    def count(self, kind: str, topic: str, n: int = 1) -> None:
        """``n`` messages of ``topic`` dropped (``kind``)."""
        per_topic = self.by_kind.setdefault(kind, {})
        per_topic[topic] = per_topic.get(topic, 0) + n

    def fault(self, text: str) -> None:
        """A fault of the pins, logged (the recorder goes on)."""
        self.logger.warning(text + " (not recorded)")

    def get(self, kind: str, topic: str) -> int:
        """Messages of ``topic`` dropped as ``kind`` so far."""
        return self.by_kind.get(kind, {}).get(topic, 0)


def tick_callback(recorder: Any, stats: TopicStats, write: Write, start_ns: int, rate: float,
                  ) -> Callable[[bytes], None]:
    """Tick topic of ``rate`` [Hz]: the n-th message (n from 0) at ``start_ns + n / rate``."""
    period, cid = NS_PER_S / rate, stats.cid

    def callback(data):
        if recorder.closed:
            return
        n = stats.received
        stats.received = n + 1
        write(cid, start_ns + int(round(n * period)), data)
    return callback


def arrival_callback(recorder: Any, stats: TopicStats, write: Write, clock: SimClock,
                     pace: float) -> Callable[[bytes], None]:
    """Tick topic in a paced run: stamped at its arrival in sim time (``pace``: sim seconds
    per wall second), from the latest ``/clock``."""
    cid = stats.cid
    monotonic_ns = time.monotonic_ns
    first_wall: list[int] = []

    def callback(data):
        if recorder.closed:
            return
        stats.received += 1
        now = monotonic_ns()
        if clock.wall_ns is not None:
            t = clock.ns + int((now - clock.wall_ns) * pace)
        else:   # no /clock yet (or not recorded): from the first arrival on
            if not first_wall:
                first_wall.append(now)
            t = clock.ns + int((now - first_wall[0]) * pace)
        if t < stats.last_ns:
            t = stats.last_ns
        stats.last_ns = t
        write(cid, t, data)
    return callback


def clock_callback(recorder: Any, stats: TopicStats, write: Write, clock: SimClock,
                   sets_clock: bool = False) -> Callable[[bytes], None]:
    """Stamped with the latest ``/clock`` time; ``sets_clock`` (``/clock`` itself): with its
    own time, which becomes the latest sim time (malformed: as it came, the clock unchanged)."""
    cid = stats.cid

    def callback(data: bytes) -> None:
        if recorder.closed:
            return
        stats.received += 1
        if sets_clock and len(data) >= CLOCK_BYTES:
            clock.ns = clock_time_ns(data)
            clock.wall_ns = time.monotonic_ns()
        write(cid, clock.ns, data)
    return callback
