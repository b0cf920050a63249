# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The progress of a graph of node processes, from each plant's status on ``/diagnostics``.

The plant publishes its tick, sim time and real-time factor there once per wall
second (diagnostic_msgs/DiagnosticArray, :mod:`halfev_ros.io.diagnostics`). The
launcher reads nothing else: a reader of a tick topic would count among the
subscribers a lockstep plant waits for, and could let it start before the
recorder is connected. Nothing is latched: the monitor takes the next status
(within a second), and keeps the latest status of every node of the graph's
namespaces, so the launcher can name the nodes that end in WARN or ERROR. A status
is taken only from the node it speaks for (:class:`halfev_ros.nodes.pinning.OwnNodes`):
a spoofed plant status (another node publishing ``halfev/plant``) moves no progress
line and is counted as foreign (:meth:`PlantProgress.warnings` says so).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import IO, TYPE_CHECKING, Any

from halfev_ros.graph.params import node_fqn
from halfev_ros.io import diagnostics as D

if TYPE_CHECKING:   # rclpy is imported where the progress starts
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    from halfev_ros.nodes.pinning import OwnNodes


def progress_text(latest: Mapping[str, Mapping[str, Any]], namespaces: Sequence[str]) -> str:
    """Each plant's sim time and the first one's real-time factor, for the progress line.

    ``latest``: {plant fully qualified name: its latest diagnostics (dict)}.
    """
    parts = []
    for ns in namespaces:
        d = latest.get(node_fqn(ns, "plant"))
        label = ns if ns not in ("", "/") else ""
        if d is None:
            parts.append(f"{label} waiting for the plant".lstrip())
        else:
            parts.append(f"{label} t {d.get('sim_time', 0.0):7.3f} s".lstrip())
    first = latest.get(node_fqn(namespaces[0], "plant"), {}) if namespaces else {}
    rtf = first.get("real_time_factor")
    tail = f"  RTF {rtf:5.3f}x" if rtf is not None else ""
    return " | ".join(parts) + tail + "  "


# Statuses the monitor's reader holds between two spins (a few per node and second).
READER_DEPTH = 1000


class PlantProgress:
    """A small rclpy node that keeps the latest ``diagnostics`` of each vehicle's plant.

    Created on the first :meth:`text` call (inside the launcher's signal guard),
    spun there without blocking; :meth:`close` ends it.
    """

    # Callbacks taken per text() call at most: diagnostics come once a second per node.
    SPINS = 20

    def __init__(self, namespaces: Iterable[str]) -> None:
        self.namespaces = list(namespaces)
        self.latest: dict[str, Any] = {}   # plant fully qualified name -> its latest key-values
        # node fully qualified name -> (level, message) of its latest status
        self.levels: dict[str, tuple[int, str]] = {}
        self.received = 0  # statuses taken, of any node
        self.arrived = 0   # messages that arrived (taken, held or foreign)
        # (context, node, executor) once started
        self._ros: tuple[Context, Node, SingleThreadedExecutor] | None = None
        self._hardware = {D.hardware_id(ns) for ns in self.namespaces}
        # "topic" -> messages not taken (not from the node they speak for)
        self.foreign: dict[str, int] = {}
        self.foreign_notes: list[str] = []   # one line per foreign publisher
        self._own: OwnNodes | None = None   # once started

    def start(self) -> None:
        """Subscribe now (before the nodes start: their every status is heard)."""
        if self._ros is None:
            self._start()

    def _start(self):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions

        from halfev_ros.nodes.guard import DIAGNOSTICS_QOS
        context = Context()
        # signals are the launcher's (StopOnSignal): this reader only listens
        rclpy.init(args=[], context=context, signal_handler_options=SignalHandlerOptions.NO)
        node = rclpy.create_node("launch_progress", context=context,
                                 start_parameter_services=False)
        from rclpy.serialization import deserialize_message

        from halfev_ros.nodes.pinning import OwnNodes, diagnostics_claims
        self._own = OwnNodes(node, D.TOPIC, self, diagnostics_claims,
                             lambda data, _stamp: self.on_diagnostics(
                                 deserialize_message(bytes(data), DiagnosticArray)))
        # a deep reader history: spun only now and then, it must still hold each node's last
        # status when the graph stops (every node sends one then)
        from rclpy.qos import QoSProfile
        qos = QoSProfile(depth=READER_DEPTH, history=DIAGNOSTICS_QOS.history,
                         reliability=DIAGNOSTICS_QOS.reliability,
                         durability=DIAGNOSTICS_QOS.durability)
        take = self._own.callback

        def arrived(*args):
            self.arrived += 1   # every message, taken or not (drain waits for the last)
            take(*args)
        # rclpy reads the signature to hand it the MessageInfo too
        arrived.__signature__ = take.__signature__  # type: ignore[attr-defined]
        node.create_subscription(DiagnosticArray, D.TOPIC, arrived, qos, raw=True)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        self._ros = (context, node, executor)

    def on_diagnostics(self, msg: Any) -> None:   # a diagnostic_msgs/msg/DiagnosticArray
        """Keep the latest status of each node of this graph's namespaces (every node
        publishes on ``/diagnostics``; other graphs' and other packages' statuses are left
        out), and each plant's key-values."""
        for status in msg.status:
            name = D.node_of(status.name)
            if name is None or status.hardware_id not in self._hardware:
                continue
            self.received += 1
            self.levels[name] = (status.level[0] if status.level else D.STALE, status.message)
            if name.rsplit("/", 1)[-1] == "plant":
                self.latest[name] = D.unflatten((kv.key, kv.value) for kv in status.values)

    # the OwnNodes report: what it did not take
    def count(self, kind: str, topic: str, n: int = 1) -> None:
        self.foreign[topic] = self.foreign.get(topic, 0) + n

    def fault(self, text: str) -> None:
        self.foreign_notes.append(text)

    def warnings(self) -> list[tuple[str, str, str]]:
        """``[(node, level name, message)]`` of the nodes whose latest status is not OK, and
        a ``(topic, "FOREIGN", ...)`` line per topic with messages not taken."""
        out = [(name, D.LEVEL_NAMES[min(level, D.STALE)], message)
               for name, (level, message) in sorted(self.levels.items()) if level != D.OK]
        for topic, n in sorted(self.foreign.items()):
            out.append(("foreign publisher(s)", "statuses not taken", f"{n} on {topic}: "
                        + "; ".join(self.foreign_notes)))
        return out

    def text(self) -> str:
        """The progress text now (``run_processes``' ``progress`` callback)."""
        if self._ros is None:
            self._start()
        assert self._ros is not None
        executor = self._ros[2]
        if self._own is not None and self._own.held:
            self._own.service()
        for _ in range(self.SPINS):   # what arrived, without waiting for more
            received = self.received
            executor.spin_once(timeout_sec=0.0)
            if self.received == received:
                break
        return progress_text(self.latest, self.namespaces)

    def drain(self, limit: float = 2.0) -> None:
        """Take every status that has arrived (at most ``limit`` [s]): the last ones the
        nodes sent as they stopped."""
        if self._ros is None:
            return
        import time
        executor, end = self._ros[2], time.monotonic() + limit
        while time.monotonic() < end:
            arrived = self.arrived
            executor.spin_once(timeout_sec=0.05)
            if self._own is not None and self._own.held:
                self._own.service()
            if self.arrived == arrived:
                break

    def close(self) -> None:
        if self._ros is None:
            return
        import rclpy
        context, node, executor = self._ros
        self._ros = None
        executor.remove_node(node)
        executor.shutdown(timeout_sec=0.0)
        node.destroy_node()
        rclpy.try_shutdown(context=context)


# Wall time between two progress lines on a non-terminal [s].
LINE_PERIOD = 10.0


class ProgressLines:
    """Progress where stderr is no terminal (CI, a log file): one line ``<prog>: progress:
    <text>, <wall> s wall`` every :data:`LINE_PERIOD` seconds of wall time, none in between
    (a terminal gets the line over itself instead)."""

    def __init__(self, prog: str, period: float = LINE_PERIOD, stream: IO[str] | None = None,
                 clock: Callable[[], float] | None = None) -> None:
        import sys
        import time
        self.prog = prog
        self.period = period
        self.stream = stream or sys.stderr
        self.clock = clock or time.monotonic
        self.t0 = self.clock()
        self.next = self.t0 + period

    def due(self) -> bool:
        return self.clock() >= self.next

    def write(self, text: str) -> bool:
        """Write ``text`` as a line when one is due; returns whether it did."""
        now = self.clock()
        if now < self.next:
            return False
        self.next = now + self.period - (now - self.next) % self.period   # the 10 s grid
        self.stream.write(f"{self.prog}: progress: {text.strip()}, {now - self.t0:.0f} s wall\n")
        self.stream.flush()
        return True
