# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""A tapped tick topic's messages held from their publish calls until the next batch write.

The per-message path (stamp, count, MCAP record) cost about 2.2 us a message in Python, a
tenth of the lockstep graph's time with about 49,000 messages per sim second. The publish
call now only appends the bytes; :meth:`TapBuffer.flush` (the recorder's timer, at most
``chunk_interval / 2`` apart, and its close) stamps and writes them in one numpy batch with
the same log times (the n-th message at ``start + n / rate``, rounded half to even as
Python's ``round``), sequence numbers and bytes as one write per message.
"""

from collections.abc import Callable
from typing import Any

import numpy as np

from halfev_ros.nodes.recorder.stamping import NS_PER_S, TopicStats

# write_batch(channel id, log times [ns] (n,), payloads (n, size) uint8, wall start [s])
WriteBatch = Callable[[int, Any, Any, float], None]
Write = Callable[[int, int, bytes], None]


class TapBuffer:
    """The held messages of one tapped tick topic of ``rate`` [Hz] (``stats`` counts them)."""

    __slots__ = ("stats", "pending", "open", "_start_ns", "_period", "_write_batch", "_write")

    def __init__(self, stats: TopicStats, start_ns: int, rate: float,
                 write_batch: WriteBatch, write: Write) -> None:
        self.stats = stats
        self.pending: list[bytes] = []
        self.open = True
        self._start_ns, self._period = int(start_ns), NS_PER_S / rate
        self._write_batch, self._write = write_batch, write

    def sink(self) -> Callable[[bytes], None]:
        """The function the publish calls hand each message to (nothing once closed)."""
        append = self.pending.append
        buffer = self

        def sink(data: bytes) -> None:
            if buffer.open:
                append(data)
        return sink

    def held(self) -> int:
        """Messages taken since the last flush."""
        return len(self.pending)

    def flush(self, wall_start: float) -> None:
        """Stamp and write the held messages (node thread; ``wall_start``: monotonic time
        [s] at or before the first of them arrived, which the bag's chunk age counts from)."""
        pending = self.pending
        k = len(pending)
        if not k:
            return
        batch = pending[:k]
        del pending[:k]
        stats = self.stats
        n0 = stats.received
        stats.received = n0 + k
        size = len(batch[0])
        if size and len(set(map(len, batch))) == 1:
            # float64 n * period, half to even: the bits of int(round(n * period))
            counts = np.arange(n0, n0 + k, dtype=np.float64)
            times = np.rint(counts * self._period).astype(np.int64) + self._start_ns
            payloads = np.frombuffer(b"".join(batch), dtype=np.uint8).reshape(k, size)
            self._write_batch(stats.cid, times, payloads, wall_start)
            return
        start, period, write, cid = self._start_ns, self._period, self._write, stats.cid
        for i, data in enumerate(batch):   # messages of varying size: one at a time
            write(cid, start + int(round((n0 + i) * period)), data)

    def close(self) -> None:
        """Take no more messages (those held stay for a last :meth:`flush`)."""
        self.open = False
