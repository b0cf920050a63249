# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Taps on the tick topics' publish calls of this process: readers without DDS readers.

Every extra DDS reader of a full-rate tick topic costs its writer about 15 us a message
(measured, local or remote reader alike): a live view reading the graph over DDS slowed a
lockstep run by 30 %, a recorder's readers more than halved it. In one process a reader
takes the bytes as they are published instead: :func:`install` a :class:`Tap` before the
nodes are configured, and each raw publish function made then
(:func:`halfev_ros.nodes.backpressure.held_publish`) hands its message, after publishing it,
to the sink of every installed tap that wants the topic. A tap that ``records`` a topic
(the recorder) counts as one of its readers where the lockstep start and a controller's
activation count matched readers (:func:`readers`); a live view does not. Without a tap,
or for a topic no tap wants, the publish function is the plain one (no cost).
"""

from collections.abc import Callable
from typing import Protocol

Sink = Callable[[bytes], None]


class Tap(Protocol):
    """What a tap offers: a sink per topic it wants (resolved name), None for the others,
    and whether it stands for a reader of the topic the lockstep waits for. A sink must not
    raise, nor wait: it runs on the publishing node's tick."""

    def sink(self, topic: str) -> Sink | None: ...

    def records(self, topic: str) -> bool: ...


_installed: list[Tap] = []


def install(tap: Tap) -> None:
    """Make ``tap`` a tap of the publish functions made from now on (once; several taps
    each get every message they want, in the order installed)."""
    if not any(t is tap for t in _installed):
        _installed.append(tap)


def remove(tap: Tap) -> None:
    """Remove ``tap`` (publish functions made before keep feeding it: stop it first)."""
    _installed[:] = [t for t in _installed if t is not tap]


def sink_for(topic: str) -> Sink | None:
    """The sink of the installed taps for ``topic`` (resolved name), or None when none wants
    it; with several, one function feeding each."""
    sinks = [s for s in (t.sink(topic) for t in list(_installed)) if s is not None]
    if not sinks:
        return None
    if len(sinks) == 1:
        return sinks[0]

    def fan_out(data: bytes) -> None:
        for s in sinks:
            s(data)
    return fan_out


def readers(topic: str) -> int:
    """Installed taps that record ``topic`` (resolved name): readers of it in this process
    that no DDS match count shows."""
    return sum(1 for t in _installed if t.records(topic))
