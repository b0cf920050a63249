# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""A tap on the tick topics' publish calls of this process: a live view without DDS readers.

Every extra DDS reader of a full-rate tick topic costs its writer about 15 us a message
(measured, local or remote reader alike): a live view reading the graph over DDS slowed a
lockstep run by 30 %. In one process the view takes the bytes as they are published
instead: :func:`install` a :class:`Tap` before the nodes are configured, and each raw
publish function made then (:func:`halfev_ros.nodes.backpressure.held_publish`) hands its
message, after publishing it, to the tap's sink for the topic. Without a tap, or for a
topic the tap does not want, the publish function is the plain one (no cost).
"""

from collections.abc import Callable
from typing import Protocol

Sink = Callable[[bytes], None]


class Tap(Protocol):
    """What a tap offers: a sink per topic it wants (resolved name), None for the others.
    A sink must not raise, nor wait: it runs on the publishing node's tick."""

    def sink(self, topic: str) -> Sink | None: ...


_installed: list[Tap] = []


def install(tap: Tap) -> None:
    """Make ``tap`` the tap of the publish functions made from now on (one at a time)."""
    if _installed and _installed[0] is not tap:
        raise RuntimeError("a tap is installed already: remove() it first")
    _installed[:] = [tap]


def remove(tap: Tap) -> None:
    """Remove ``tap`` (publish functions made before keep feeding it: stop it first)."""
    if _installed and _installed[0] is tap:
        _installed.clear()


def sink_for(topic: str) -> Sink | None:
    """The installed tap's sink for ``topic`` (resolved name), or None."""
    return _installed[0].sink(topic) if _installed else None
