# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Lockstep pairing: the n-th message of each input topic belongs to tick n.

The contract's rule (:mod:`halfev_ros.contract`): every producer publishes
exactly one message per tick of its loop on a reliable KEEP_ALL topic, so a
consumer pairs the messages of its input topics by their order of arrival.
A controller node gives its per-tick computation (``step``) and its input
topics; each subscription callback decodes its message and hands the value
to the input of its topic, and ``step`` runs as soon as every input of the
tick is there::

    ticks = Lockstep(self.step, ("hall", "duty"))
    self.put_hall = ticks.input("hall")
    ...
    def on_hall(self, data):
        self.put_hall(hall_code_from_bytes(data))   # tick n runs once duty n is there too
"""

from collections import deque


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

    def __init__(self, step, topics, held=None):
        self.tick = 0
        self.topics = tuple(topics)
        held_topic, _, _ = held if held is not None else (None, 0, None)
        self.names = self.topics + ((held_topic,) if held_topic is not None else ())
        if len(self.topics) < 2 or len(set(self.names)) != len(self.names):
            raise ValueError(f"expected two distinct per-tick topics or more, got {topics}")
        self.queues = {name: deque() for name in self.names}
        self._step = step
        self._held = held
        self._inputs = {}
        self._primed = set()   # topics whose tick-0 value was given before any message

    def prime(self, topic, value):
        """Give ``topic``'s tick-0 value now (a value tick 0 has no message for, e.g. the
        limiter's current before the first tick). Until tick 0 runs it does not count as
        waiting: a node primed and idle is not waiting for a partner."""
        self.queues[topic].append(value)
        self._primed.add(topic)

    def input(self, topic):
        """The function that hands one value of ``topic`` to the pairing (``put(value)``)."""
        if topic not in self._inputs:
            if topic not in self.queues:
                raise KeyError(f"{topic!r} is not an input of this lockstep ({self.names})")
            self._inputs[topic] = self._make_input(topic)
        return self._inputs[topic]

    def _make_input(self, topic):
        if len(self.topics) > 2:
            return self._general_input(topic)
        first, second = (self.queues[n] for n in self.topics)
        if self._held is not None:
            return self._held_input(topic, first, second)
        step = self._step
        mine, other = (first, second) if topic == self.topics[0] else (second, first)
        pairing = self
        # Without a slower topic at most one queue holds values: a value whose partner is
        # waiting completes the tick at once, otherwise it waits.
        if mine is first:
            def put(value):
                if other:
                    step(value, other.popleft())
                    pairing.tick += 1
                else:
                    mine.append(value)
        else:
            def put(value):
                if other:
                    step(other.popleft(), value)
                    pairing.tick += 1
                else:
                    mine.append(value)
        return put

    def _held_input(self, topic, first, second):
        held_topic, ratio, take = self._held
        held = self.queues[held_topic]
        step = self._step
        pairing = self

        def run():
            while first and second:
                if pairing.tick % ratio == 0:
                    if not held:
                        return
                    take(held.popleft())
                step(first.popleft(), second.popleft())
                pairing.tick += 1

        if topic == held_topic:
            def put(value):
                held.append(value)
                run()
            return put
        mine, other = (first, second) if topic == self.topics[0] else (second, first)

        def put(value):
            mine.append(value)
            if other:
                run()
        return put

    def _general_input(self, topic):
        """Three or more per-tick topics: a tick runs once each of their queues holds a value
        (and, every ``ratio``-th tick, the slower topic's)."""
        per_tick = [self.queues[n] for n in self.topics]
        held_topic, ratio, take = self._held if self._held is not None else (None, 0, None)
        held = self.queues.get(held_topic)
        step = self._step
        pairing = self

        def run():
            while all(per_tick):
                if held is not None and pairing.tick % ratio == 0:
                    if not held:
                        return
                    take(held.popleft())
                step(*[q.popleft() for q in per_tick])
                pairing.tick += 1

        mine = self.queues[topic]

        def put(value):
            mine.append(value)
            run()
        return put

    def ready(self, *topics):
        """True if a value of every one of ``topics`` is waiting."""
        return all(self.queues[n] for n in topics)

    def lengths(self):
        """Values waiting per topic, in :attr:`names` order."""
        return tuple(len(self.queues[n]) for n in self.names)

    def pending(self):
        """``{topic: values waiting}`` of the topics that have any."""
        primed = self._primed if self.tick == 0 else ()
        out = {n: len(q) - (n in primed) for n, q in self.queues.items()}
        return {n: k for n, k in out.items() if k}
