# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Lockstep pairing: the n-th message of each input topic belongs to tick n.

The contract's rule (:mod:`halfev_ros.contract`): every producer publishes
exactly one message per tick of its loop on a reliable KEEP_ALL topic, so a
consumer pairs the messages of its input topics by their order of arrival.
A controller node gives its per-tick computation (``step``) and its input
topics; the input of a topic (with its decoder, the subscription callback itself)
decodes each message and hands the value on, and ``step`` runs as soon as every
input of the tick is there::

    ticks = Lockstep(self.step, ("hall", "duty"))
    on_hall = ticks.input("hall", decode_hall)   # tick n runs once duty n is there too
"""

from collections import deque
from collections.abc import Callable, Iterable
from typing import Any

Put = Callable[[Any], None]


def _same(value: Any) -> Any:
    return value


class Lockstep:
    """Pairs two (or more) per-tick topics, and optionally one slower topic, into ticks,
    runs ``step``.

    :param step: ``step(a, b)`` with tick n's values of the topics, in ``topics`` order
        (``step(a, b, c)`` for three).
    :param topics: the names of the topics with one message per tick.
    :param held: optional ``(topic, ratio, take)``: a topic with one message every ``ratio``
        ticks (a slower loop); its m-th value goes to ``take(value)`` just before tick
        ``m * ratio`` runs, and that tick waits for it.

    :attr:`tick` counts the ticks run. The queues are only for values waiting for their
    partner; the watchdog (:meth:`halfev_ros.nodes.guard.InputGuard.watch`) reads their
    :meth:`lengths` and :meth:`pending`.
    """

    def __init__(self, step: Callable[..., None], topics: Iterable[str],
                 held: tuple[str, int, Put] | None = None) -> None:
        self.tick = 0
        self.topics = tuple(topics)
        held_topic, _, _ = held if held is not None else (None, 0, None)
        self.names = self.topics + ((held_topic,) if held_topic is not None else ())
        if len(self.topics) < 2 or len(set(self.names)) != len(self.names):
            raise ValueError(f"expected two distinct per-tick topics or more, got {topics}")
        self.queues: dict[str, deque[Any]] = {name: deque() for name in self.names}
        self._step = step
        self._held = held
        self._inputs: dict[tuple[str, Callable[[Any], Any]], Put] = {}
        self._primed: set[str] = set()   # topics whose tick-0 value was given before any message

    def prime(self, topic: str, value: Any) -> None:
        """Give ``topic``'s tick-0 value now (a value tick 0 has no message for, e.g. the
        limiter's current before the first tick). Until tick 0 runs it does not count as
        waiting: a node primed and idle is not waiting for a partner."""
        self.queues[topic].append(value)
        self._primed.add(topic)

    def input(self, topic: str, decode: Callable[[Any], Any] = _same) -> Put:
        """The function that hands one message of ``topic`` to the pairing (``put(data)``):
        its value is ``decode(data)`` (default: the data itself)."""
        key = (topic, decode)
        if key not in self._inputs:
            if topic not in self.queues:
                raise KeyError(f"{topic!r} is not an input of this lockstep ({self.names})")
            self._inputs[key] = self._make_input(topic, decode)
        return self._inputs[key]

    def _make_input(self, topic: str, decode: Callable[[Any], Any]) -> Put:
        # the decode is called inside the put: one Python call per message for both
        if len(self.topics) > 2:
            return self._general_input(topic, decode)
        first, second = (self.queues[n] for n in self.topics)
        if self._held is not None:
            return self._held_input(topic, first, second, decode)
        step = self._step
        mine, other = (first, second) if topic == self.topics[0] else (second, first)
        pairing = self
        # Without a slower topic at most one queue holds values: a value whose partner is
        # waiting completes the tick at once, otherwise it waits.
        if mine is first:
            def put(value: Any) -> None:
                value = decode(value)
                if other:
                    step(value, other.popleft())
                    pairing.tick += 1
                else:
                    mine.append(value)
        else:
            def put(value: Any) -> None:
                value = decode(value)
                if other:
                    step(other.popleft(), value)
                    pairing.tick += 1
                else:
                    mine.append(value)
        return put

    def _held_input(self, topic: str, first: deque[Any], second: deque[Any],
                    decode: Callable[[Any], Any]) -> Put:
        assert self._held is not None
        held_topic, ratio, take = self._held
        held = self.queues[held_topic]
        step = self._step
        pairing = self

        def run() -> None:
            while first and second:
                if pairing.tick % ratio == 0:
                    if not held:
                        return
                    take(held.popleft())
                step(first.popleft(), second.popleft())
                pairing.tick += 1

        if topic == held_topic:
            def put_held(value: Any) -> None:
                held.append(decode(value))
                run()
            return put_held
        mine, other = (first, second) if topic == self.topics[0] else (second, first)

        def put(value: Any) -> None:
            mine.append(decode(value))
            if other:
                run()
        return put

    def _general_input(self, topic: str, decode: Callable[[Any], Any]) -> Put:
        """Three or more per-tick topics: a tick runs once each of their queues holds a value
        (and, every ``ratio``-th tick, the slower topic's)."""
        per_tick = [self.queues[n] for n in self.topics]
        held_topic, ratio, take = self._held if self._held is not None else ("", 1, _same)
        held = self.queues.get(held_topic)
        step = self._step
        pairing = self

        def run() -> None:
            while all(per_tick):
                if held is not None and pairing.tick % ratio == 0:
                    if not held:
                        return
                    take(held.popleft())
                step(*[q.popleft() for q in per_tick])
                pairing.tick += 1

        mine = self.queues[topic]

        def put(value: Any) -> None:
            mine.append(decode(value))
            run()
        return put

    def ready(self, *topics: str) -> bool:
        """True if a value of every one of ``topics`` is waiting."""
        return all(self.queues[n] for n in topics)

    def lengths(self) -> tuple[int, ...]:
        """Values waiting per topic, in :attr:`names` order."""
        return tuple(len(self.queues[n]) for n in self.names)

    def pending(self) -> dict[str, int]:
        """``{topic: values waiting}`` of the topics that have any."""
        primed = self._primed if self.tick == 0 else ()
        out = {n: len(q) - (n in primed) for n, q in self.queues.items()}
        return {n: k for n, k in out.items() if k}
