# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""SIGINT and SIGTERM as a request: the one signal helper of node processes and launchers.

Under :class:`StopOnSignal` a signal only sets :attr:`StopOnSignal.requested` and calls
``on_signal()``, instead of interrupting whatever runs (a bag write, a callback that is
publishing); the caller stops at a safe point.
"""

import signal
import threading
from collections.abc import Callable
from types import FrameType
from typing import Any

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


def raise_interrupt() -> None:
    """An ``on_signal`` of :class:`StopOnSignal`: SIGTERM (or an ignored SIGINT) interrupts
    like Ctrl-C does."""
    raise KeyboardInterrupt


class StopOnSignal:
    """Context manager: SIGINT and SIGTERM set :attr:`requested` (the signal number) instead
    of interrupting whatever runs (a bag write, a node starting). ``on_signal()`` is called
    in the handler too (it may raise, e.g. KeyboardInterrupt before a graph exists).
    Outside the main thread (where Python cannot take signals) it does nothing."""

    def __init__(self, on_signal: Callable[[], None] | None = None) -> None:
        self.requested: int | None = None
        self.on_signal = on_signal
        self._previous: dict[int, Any] = {}

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        self.requested = signum
        if self.on_signal is not None:
            self.on_signal()

    def __enter__(self) -> "StopOnSignal":
        if threading.current_thread() is threading.main_thread():
            for sig in STOP_SIGNALS:
                self._previous[sig] = signal.signal(sig, self._handle)
        return self

    def __exit__(self, *exc: object) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
