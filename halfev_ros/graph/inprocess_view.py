# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The Foxglove live view of ``halfev-launch --foxglove`` for a graph in this process.

The tick topics reach the view from the nodes' publish calls (:mod:`halfev_ros.nodes.tap`),
not through DDS readers, which would slow the graph's writers; ``/diagnostics`` and
``faults`` (a few messages a second) through a node of the view on the graph's executor.
What is served, and at which log time, is what the bridge process serves with
``--processes`` (:mod:`halfev_ros.nodes.foxglove_bridge`): every speed-loop topic,
``/clock``, ``faults`` and ``/diagnostics`` at full rate, the current-loop topics at most
``current_rate`` per second of sim time; log time the message's header stamp where it has
one, else the latest ``/clock``.
"""

import contextlib
from collections.abc import Callable, Iterable
from typing import Any

from halfev_ros.io.cdr.message import clock_time_ns, header_stamp_ns_from_bytes
from halfev_ros.io.foxglove import Decimator, LiveView
from halfev_ros.nodes import tap
from halfev_ros.nodes.foxglove_bridge import SPEED_DEPTH, STAMPED, served_topics
from halfev_ros.nodes.tap import Sink


class InProcessView:
    """A :class:`LiveView` fed by this process's nodes: :meth:`start` it before the graph's
    nodes are configured, :meth:`attach` it to the graph, :meth:`stop` it at the end."""

    def __init__(self, host: str, port: int, namespaces: Iterable[str],
                 current_rate: float) -> None:
        self.topics = served_topics(list(namespaces))
        self.view = LiveView(host, port, [(t, ty) for t, ty, _ in self.topics])
        self.address = self.view.address
        self.clock_ns = 0
        self.counts: dict[str, int] = {}
        self.failures = 0
        self.first_failure = ""
        self._decimate = Decimator(current_rate)
        self._counters: dict[str, list[int]] = {}
        self._tapped: set[str] = set()   # the tick topics a node of ours publishes
        self._loops = {t: (ty, loop) for t, ty, loop in self.topics}
        self._node: Any = None
        self._graph: Any = None
        self._stopped = False

    def start(self) -> "InProcessView":
        """Install the view as this process's tap (:func:`halfev_ros.nodes.tap.install`)."""
        tap.install(self)
        return self

    def sink(self, topic: str) -> Sink | None:
        """The sink of a tick topic the view serves (the :class:`~halfev_ros.nodes.tap.Tap`
        protocol); None for the others."""
        made = self._make_sink(topic)
        if made is not None:
            self._tapped.add(topic)
        return made

    def records(self, topic: str) -> bool:
        """False: a live view is no reader the lockstep waits for (the Tap protocol)."""
        return False

    def _make_sink(self, topic: str) -> Sink | None:
        type_name, loop = self._loops.get(topic, (None, "event"))
        if loop == "event":
            return None
        if topic == "/clock":
            return self._clock_sink()
        if loop == "current":
            return self._current_sink(topic)
        return self._speed_sink(topic, type_name in STAMPED)

    def _log(self, topic: str, data: bytes, t_ns: int) -> None:
        """Send one message (the event topics' path)."""
        if self._stopped:
            return
        try:
            self.view.log(topic, data, t_ns)
        except Exception as exc:  # noqa: BLE001 - a message not served must not stop the run
            self._failed(topic, exc)
            return
        self.counts[topic] = self.counts.get(topic, 0) + 1

    def _failed(self, topic: str, exc: Exception) -> None:
        self.failures += 1
        self.first_failure = self.first_failure or f"{topic}: {exc!r}"

    # The tick topics' sinks run on every publish of the graph's hot path: each holds its
    # channel's log function and its count, no lookup per message (measured: the view
    # costs the lockstep run ~5 % without a client).
    def _counted(self, topic: str) -> tuple[Callable[..., None], list[int]]:
        count = self._counters.setdefault(topic, [0])   # one per topic: a node reconfigured
        return self.view.channel_log(topic), count

    def _clock_sink(self) -> Sink:
        log, count = self._counted("/clock")

        def sink(data: bytes) -> None:
            if len(data) >= 12:
                self.clock_ns = clock_time_ns(data)
            try:
                log(data, log_time=self.clock_ns)
                count[0] += 1
            except Exception as exc:  # noqa: BLE001 - a message not served must not stop the run
                self._failed("/clock", exc)
        return sink

    def _speed_sink(self, topic: str, stamped: bool) -> Sink:
        log, count = self._counted(topic)

        def sink(data: bytes) -> None:
            stamp = header_stamp_ns_from_bytes(data) if stamped else None
            try:
                log(data, log_time=self.clock_ns if stamp is None else stamp)
                count[0] += 1
            except Exception as exc:  # noqa: BLE001 - a message not served must not stop the run
                self._failed(topic, exc)
        return sink

    def _current_sink(self, topic: str) -> Sink:
        log, count = self._counted(topic)
        period = self._decimate.period_ns
        due = [0]

        def sink(data: bytes) -> None:   # the first message at or after each period
            t = self.clock_ns
            if t < due[0]:
                return
            due[0] = t + period
            try:
                log(data, log_time=t)
                count[0] += 1
            except Exception as exc:  # noqa: BLE001 - a message not served must not stop the run
                self._failed(topic, exc)
        return sink

    def attach(self, graph: Any) -> None:
        """Serve the event topics (``/diagnostics``, ``faults``) from a node on the executor
        of ``graph`` (a :class:`halfev_ros.graph.inprocess.InProcessGraph`), and the tick
        topics no node of ours publishes (a role played by a node of yours, ``--external``)
        through readers of that node, as the bridge process reads them."""
        import rclpy
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

        from halfev_ros import contract
        node = rclpy.create_node("halfev_foxglove_view", context=graph.context,
                                 start_parameter_services=False)
        qos = QoSProfile(depth=SPEED_DEPTH, history=HistoryPolicy.KEEP_LAST,
                         reliability=ReliabilityPolicy.BEST_EFFORT)
        for topic, type_name, loop in self.topics:
            if loop == "event":
                node.create_subscription(contract.msg_class(type_name), topic,
                                         lambda data, topic=topic: self._log(topic, data,
                                                                             self.clock_ns),
                                         qos, raw=True)
            elif topic not in self._tapped:
                forward = self._make_sink(topic)
                if forward is None:
                    continue
                node.create_subscription(contract.msg_class(type_name), topic, forward,
                                         QoSProfile(depth=1 if loop == "current"
                                                    else SPEED_DEPTH,
                                                    history=HistoryPolicy.KEEP_LAST,
                                                    reliability=ReliabilityPolicy.BEST_EFFORT),
                                         raw=True)
        graph.executor.add_node(node)
        self._node, self._graph = node, graph

    def detach(self) -> None:
        """Take the view's node off the graph (before the graph shuts down)."""
        node, self._node = self._node, None
        if node is not None:
            # the graph may be shut down already: its executor and context gone
            with contextlib.suppress(Exception):
                self._graph.executor.remove_node(node)
            with contextlib.suppress(Exception):
                node.destroy_node()

    def stop(self) -> list[str]:
        """Stop serving (the tap removed, the node detached, the server closed); returns the
        lines the bridge process ends with (``served: TOPIC N, ...``, a message not served)."""
        if self._stopped:
            return []
        self._stopped = True
        tap.remove(self)
        self.detach()
        self.view.close()
        for topic, count in self._counters.items():
            if count[0]:
                self.counts[topic] = self.counts.get(topic, 0) + count[0]
        lines = ["served: " + ", ".join(f"{k} {v}" for k, v in sorted(self.counts.items()))]
        if self.failures:
            lines.append(f"halfev-foxglove-bridge: {self.failures} message(s) not served, the "
                         f"first: {self.first_failure}")
        return lines
