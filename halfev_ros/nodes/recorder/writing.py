# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Where the recorder's messages go: straight into the bag, or through a writer thread.

In the node thread every callback writes into the file at once. With a
writer thread the callbacks only append to an in-memory queue (nothing is
dropped) and the thread writes; a growing backlog is warned about.
"""

import collections
import contextlib
import threading
import time
from collections.abc import Callable
from typing import Any

from halfev_ros.io.bag import BagError

BACKLOG_WARNING_PERIOD = 5.0   # s between two backlog warnings at most
IDLE_SLEEP = 0.0005            # s, writer thread poll when the queue is empty


class BagSink:
    """The per-message write path into ``writer`` (a :class:`halfev_ros.io.bag.BagWriter`)."""

    def __init__(self, writer: Any, threaded: bool, backlog_limit: int, logger: Any) -> None:
        self.writer = writer
        self.logger = logger
        self.queue: collections.deque[Any] = collections.deque()
        self.batches: collections.deque[Any] = collections.deque()   # of tapped topics
        self._backlog_limit = int(backlog_limit)
        self._last_warning = 0.0
        self._stop = threading.Event()
        self.thread = None
        if threaded:
            self.thread = threading.Thread(target=self._run, name="bag_writer", daemon=True)
            self.thread.start()

    def write_function(self) -> Callable[[int, int, bytes], None]:
        """``f(cid, t, data)``: write one message (or queue it for the thread)."""
        if self.thread is None:
            return self.writer.fast_writer()
        append = self.queue.append
        return lambda cid, t, data: append((cid, t, data))

    def write_batch_function(self) -> Callable[[int, Any, Any, float], None]:
        """``f(cid, times, payloads, wall_start)``: write a batch of one channel (or queue it
        for the thread); see ``McapWriter.write_batch``."""
        if self.thread is None:
            return self.writer.fast_batch_writer()
        append = self.batches.append
        return lambda cid, times, payloads, wall: append((cid, times, payloads, wall))

    def _run(self):
        q, batches = self.queue, self.batches
        write, write_batch = self.writer.fast_writer(), self.writer.fast_batch_writer()
        while True:
            try:
                cid, t, data = q.popleft()
            except IndexError:
                if batches:   # (a channel's batches and single messages never mix)
                    # an error is kept as the writer's, which the node reports
                    with contextlib.suppress(BagError):
                        write_batch(*batches.popleft())
                    continue
                if self._stop.is_set():
                    return
                self.writer.flush_if_due()
                time.sleep(IDLE_SLEEP)
                continue
            write(cid, t, data)

    def service(self) -> None:
        """Periodic upkeep: close due chunks (node thread) or warn about a backlog."""
        if self.thread is None:
            self.writer.flush_if_due()
            return
        backlog = len(self.queue) + sum(len(b[1]) for b in list(self.batches))
        now = time.monotonic()
        if backlog > self._backlog_limit and now - self._last_warning > BACKLOG_WARNING_PERIOD:
            self._last_warning = now
            self.logger.warning(f"bag writer is {backlog} messages behind; "
                                "they are queued in memory, not dropped")

    def stop(self) -> None:
        """Write what is queued and stop the thread."""
        if self.thread is not None:
            self._stop.set()
            self.thread.join()
