# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Log times of the recorded messages: the per-topic subscription callbacks.

The contract's topics carry no header stamp, so the recorder stamps them in
sim time: the n-th message of a tick topic at ``start + n / rate``, ``/clock``
at its own time, any other topic at the latest ``/clock`` received. Each
callback counts the message and hands ``(channel, log time, bytes)`` to the
writer, unless the recorder is closed.
"""

from halfev_ros.io.cdr.message import clock_time_ns

NS_PER_S = 1_000_000_000


class TopicStats:
    """One recorded topic: name, type, bag channel id, messages received and lost."""
    __slots__ = ("name", "type", "cid", "received", "lost")

    def __init__(self, name, type_name, cid):
        self.name, self.type, self.cid = name, type_name, cid
        self.received = 0
        self.lost = 0


class SimClock:
    """The latest ``/clock`` time [ns] received (``start_ns`` before the first one)."""
    __slots__ = ("ns",)

    def __init__(self, start_ns):
        self.ns = start_ns


def tick_callback(recorder, stats, write, start_ns, rate):
    """Tick topic of ``rate`` [Hz]: the n-th message (n from 0) at ``start_ns + n / rate``."""
    period, cid = NS_PER_S / rate, stats.cid

    def callback(data):
        if recorder.closed:
            return
        n = stats.received
        stats.received = n + 1
        write(cid, start_ns + int(round(n * period)), data)
    return callback


def clock_callback(recorder, stats, write, clock):
    """``/clock``: stamped with its own time, which becomes the latest sim time."""
    cid = stats.cid

    def callback(data):
        if recorder.closed:
            return
        stats.received += 1
        t = clock_time_ns(data)
        clock.ns = t
        write(cid, t, data)
    return callback


def latest_clock_callback(recorder, stats, write, clock):
    """Any other topic: stamped with the latest ``/clock`` time."""
    cid = stats.cid

    def callback(data):
        if recorder.closed:
            return
        stats.received += 1
        write(cid, clock.ns, data)
    return callback
