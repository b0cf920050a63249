# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Input checks, rejection counting and the lockstep watchdog shared by the nodes.

A rejected message is replaced by a documented safe value (so lockstep keeps
its one-message-per-tick pairing), counted per topic, reported with a
throttled warning and summarised on ``/diagnostics``
(diagnostic_msgs/DiagnosticArray, one status per node, :mod:`halfev_ros.io.diagnostics`):
every second of wall time (steady clock) and, at most every PUBLISH_MIN_GAP, on a
change. The status's key-values flatten the payload of :meth:`InputGuard.diagnostics`::

    {"node": "/plant", "rejected": {"gates": 3}, "faults": ["..."], ...node fields}

(``rejected.gates = 3``, ``faults.1 = ...``; every fault text, none left out).

Details: docs/nodes.md.
"""

import contextlib
import math
import time
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any, Protocol

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from halfev_ros.io import diagnostics as D
from halfev_ros.io.cdr.topics import phase_currents_from_bytes
from halfev_ros.nodes.decode import float64_array_data
from halfev_ros.nodes.qos import event_publisher

if TYPE_CHECKING:
    from halfev_ros.nodes.base import HalfevNode

LOG_PERIOD = 2.0   # s between two log messages about the same kind of message and topic
PUBLISH_PERIOD = 1.0     # s of wall time between two statuses when nothing changes
PUBLISH_MIN_GAP = 0.1    # s of wall time at least between two statuses (a flood of changes)
# What ROS tools expect on /diagnostics (diagnostic_updater: reliable, volatile, keep last);
# depth 10 keeps a burst of changes from overwriting a status before a reader takes it.
DIAGNOSTICS_QOS = QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST,
                             reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.VOLATILE)
# what a count of :meth:`InputGuard.count` means
KINDS = {"foreign": "from a foreign publisher, dropped", "lost": "lost (sequence gap)",
         "repeated": "repeated, dropped", "stale": "older than their validity, dropped",
         "held_back": "held back by a stalled reader, sent late"}


class WaitingInputs(Protocol):
    """What the lockstep watchdog reads of a node's pairing (:class:`~halfev_ros.nodes.
    lockstep.Lockstep`): the ticks run and the values waiting for their partners."""

    @property
    def tick(self) -> int: ...

    def lengths(self) -> tuple[int, ...]: ...

    def pending(self) -> dict[str, int]: ...


class Producers(Protocol):
    """What the guard reads of a node's pinned producers (:class:`~halfev_ros.nodes.pinning.
    ProducerPins`): to name a producer and to report them on ``/diagnostics``."""

    pinned: dict[str, tuple[bytes, str]]

    def publishers_of(self, topic: str) -> dict[bytes, str]: ...

    def foreign_names(self, topic: str) -> list[str]: ...

    def diagnostics(self) -> dict[str, Any]: ...


def _expects(topic: str) -> str:
    """What the role producing ``topic`` answers, for the watchdog's line ('' for none)."""
    from halfev_ros import contract
    role = contract.producer_role(topic)
    return f"; the {role} role expects {contract.ROLES[role].answers}" if role else ""


class InputGuard:
    """Checks of one node's inputs, its rejection counts and faults, its ``/diagnostics``."""

    def __init__(self, node: "HalfevNode") -> None:
        self.node = node
        self.rejected: dict[str, int] = {}
        self.dropped: dict[str, dict[str, int]] = {}   # kind -> {topic: messages}, see above
        self.faults: list[str] = []
        self.pins: Producers | None = None   # the node's pinned producers (attach_pins)
        self._logged: dict[tuple[str, str], float] = {}   # (kind, topic) -> its last log [s]
        self._dirty = False
        # optional callable -> dict of node fields for every diagnostics
        self.extra: Callable[[], dict[str, Any]] | None = None
        self._last_published = -math.inf   # monotonic time [s] of the last status
        self.diag_pub = event_publisher(node, DiagnosticArray, D.TOPIC, DIAGNOSTICS_QOS)
        # a callback without arguments: rclpy hands a TimerInfo to one that takes one
        self.diag_timer = node.create_timer(PUBLISH_MIN_GAP, lambda: self.publish_diagnostics(),
                                            clock=node.steady_clock)
        done = getattr(node, "done", None)
        if done is not None:
            # the last status (ERROR with the reason when the node failed) goes out as it stops
            done.add_done_callback(lambda _future: self.publish_diagnostics(force=True))

    def attach_pins(self, pins: Producers) -> None:
        """The node's pinned producers: counted here, named by the watchdog, reported."""
        self.pins = pins

    # ---- checks -------------------------------------------------------------------------
    def reject(self, topic: str, reason: str) -> None:
        """A rejected message of ``topic`` (its safe value applied): counted, logged."""
        self.rejected[topic] = self.rejected.get(topic, 0) + 1
        self._dirty = True
        if self._log_due(("rejected", topic)):
            self.node.get_logger().warning(f"rejected a '{topic}' message: {reason} (safe value "
                                           f"applied; {self.rejected[topic]} so far)")

    def count(self, kind: str, topic: str, n: int = 1) -> None:
        """``n`` messages of ``topic`` dropped before the node (``kind``: foreign, lost, ...)."""
        per_topic = self.dropped.setdefault(kind, {})
        per_topic[topic] = per_topic.get(topic, 0) + n
        self._dirty = True
        if self._log_due((kind, topic)):
            self.node.get_logger().warning(f"'{topic}': {n} message(s) {KINDS.get(kind, kind)} "
                                           f"({per_topic[topic]} so far)")

    def _log_due(self, key: tuple[str, str]) -> bool:
        """At most one message per ``key`` every LOG_PERIOD [s] (a flood must not cost a log
        call per message: rclpy's own throttle inspects the caller's frame every time)."""
        now = time.monotonic()
        if now - self._logged.get(key, -math.inf) < LOG_PERIOD:
            return False
        self._logged[key] = now
        return True

    def mark(self) -> None:
        """Something worth a fresh diagnostics message happened (e.g. a fault cleared)."""
        self._dirty = True

    def fault(self, text: str) -> None:
        """A fault of the run: kept (every one goes out on ``/diagnostics``) and logged."""
        self.faults.append(text)
        self._dirty = True
        self.node.get_logger().error(text)

    def error_throttled(self, key: str, text: str) -> None:
        """Log ``text`` as an error at most once per LOG_PERIOD for ``key`` (a repeated event
        whose every occurrence the node counts itself); marks a change."""
        self._dirty = True
        if self._log_due(("error", key)):
            self.node.get_logger().error(text)

    def hall_code(self, d: Sequence[int] | None) -> int:
        """Packed Hall code of [HA, HB, HC]; 0 (invalid: all switches off) if malformed."""
        if d is None:
            self.reject("hall", "malformed message")
            return 0
        if len(d) != 3 or d[0] > 1 or d[1] > 1 or d[2] > 1:
            self.reject("hall", f"expected 3 values of 0 or 1, got {list(d)}")
            return 0
        code = 4 * d[0] + 2 * d[1] + d[2]   # the packing of model.commutation.hall_from_bits
        if code == 0 or code == 7:
            self.reject("hall", f"invalid Hall code {d[0]}{d[1]}{d[2]} (a sensor fault): all "
                        "switches off")
        return code

    def phase_currents(self, data: bytes) -> tuple[float, float, float]:
        """(ia, ib, ic) [A] of a ``phase_currents`` message: one unpack of the usual layout,
        anything else (another layout, a non-finite value) through :meth:`vector`, which
        applies the safe zeros and counts the rejection."""
        currents = phase_currents_from_bytes(data)
        if currents is None or (currents[0] + currents[1] + currents[2]) * 0.0 != 0.0:
            d = self.vector(float64_array_data(data, 3), "phase_currents", 3, (0.0, 0.0, 0.0))
            return d[0], d[1], d[2]
        return currents

    def vector(self, d: Sequence[float] | None, topic: str, n: int, safe: Sequence[float],
               ) -> Sequence[float]:
        """``d`` if it holds ``n`` finite values, else ``safe`` (counted and reported)."""
        if d is None:
            self.reject(topic, "malformed message")
            return safe
        if len(d) != n:
            self.reject(topic, f"expected {n} values, got {len(d)}")
            return safe
        # any NaN or inf makes the sum non-finite, and non-finite * 0 is NaN (one builtin call)
        if sum(d) * 0.0 != 0.0:
            self.reject(topic, f"non-finite value in {d}")
            return safe
        return d

    def scalar(self, x: float | None, topic: str, safe: float, lo: float = -math.inf,
               hi: float = math.inf) -> float:
        """``x`` if finite and within [lo, hi], else ``safe`` (counted and reported)."""
        if x is None:
            self.reject(topic, "malformed message")
            return safe
        if not (lo <= x <= hi) or x != x or x in (math.inf, -math.inf):
            self.reject(topic, f"expected a finite value in [{lo}, {hi}], got {x}")
            return safe
        return x

    # ---- lockstep watchdog ---------------------------------------------------------------
    WATCH_PERIOD = 0.25  # s

    def watch(self, queues: WaitingInputs, missing: Callable[[], tuple[str, str]],
              timeout: float) -> None:
        """Stop the node if inputs wait longer than ``timeout`` [s] for their partner.

        Nothing is noted per message: every input either lengthens a queue or
        completes a tick, so the watchdog compares the tick count and queue
        lengths between its checks. A check that comes late (this executor
        was busy elsewhere, e.g. a first-call compile) restarts the wait.
        """
        self._queues = queues
        self._missing = missing
        self._timeout = timeout
        self._seen: tuple[int, tuple[int, ...]] | None = None
        self._since = 0.0
        self._checked: float | None = None
        self.node.create_timer(self.WATCH_PERIOD, self._check, clock=self.node.steady_clock)

    def _check(self) -> None:
        if self.node.finished:
            return
        now = self.node.now_steady()
        seen = (self._queues.tick, self._queues.lengths())
        late = self._checked is not None and now - self._checked > 4 * self.WATCH_PERIOD
        self._checked = now
        if seen != self._seen or late or not self._queues.pending():
            self._seen = seen
            self._since = now
            return
        if now - self._since > self._timeout:
            topic, producer = self._missing()
            tick = self._queues.tick
            self.node.fail(f"lockstep: no '{topic}' message from {self._producer(topic, producer)}"
                           f" for tick {tick} within {self._timeout:g} s (input_timeout; "
                           f"waiting inputs: {self._queues.pending()})" + _expects(topic))

    def _producer(self, topic: str, producer: str) -> str:
        """The producer to name: the pinned one (a user's node in its role's place), else the
        topic's publisher in the graph, else the contract's node."""
        pins = self.pins
        if pins is not None:
            if topic in pins.pinned:
                return f"node {pins.pinned[topic][1]}"
            names = sorted(set(pins.publishers_of(topic).values()))
            if names:
                return "node " + ", ".join(names)
        return f"node '{producer}'"

    def diagnostics(self) -> dict[str, Any]:
        """The diagnostics payload now (a dict; every fault, none left out)."""
        out: dict[str, Any] = {"node": self.node.get_fully_qualified_name(),
                               "rejected": dict(self.rejected),
               "faults": list(self.faults)}
        out.update({kind: dict(per_topic) for kind, per_topic in self.dropped.items()})
        if self.pins is not None:
            out.update(self.pins.diagnostics())
        lifecycle = getattr(self.node, "lifecycle_diagnostics", None)
        if lifecycle is not None:
            out.update(lifecycle())
        if self.extra is not None:
            out.update(self.extra())
        return out

    def status(self) -> DiagnosticStatus:
        """The node's ``diagnostic_msgs/DiagnosticStatus`` now."""
        payload = self.diagnostics()
        level, message = D.status_level(payload, getattr(self.node, "failure", None))
        node = self.node
        return DiagnosticStatus(
            level=bytes([level]), name=D.status_name(node.get_fully_qualified_name()),
            message=message, hardware_id=D.hardware_id(node.get_namespace()),
            values=[KeyValue(key=k, value=v) for k, v in D.key_values(payload)])

    def stamp(self) -> Time:
        """The sim time now: every ``/diagnostics`` stamp of the graph is on one clock. The
        plant (no ``use_sim_time``: it makes the sim time) gives its own (``sim_stamp``),
        the other nodes their clock under ``use_sim_time`` (the plant's ``/clock``)."""
        try:
            own = getattr(self.node, "sim_stamp", None)
            return own() if own is not None else self.node.get_clock().now().to_msg()
        except Exception:  # noqa: BLE001 - a node being destroyed: no stamp
            return Time()

    def publish_diagnostics(self, force: bool = False) -> None:
        """Publish the status when something changed (at most every PUBLISH_MIN_GAP) and
        every PUBLISH_PERIOD anyway; ``force``: now."""
        now = time.monotonic()
        since = now - self._last_published
        if not force and since < (PUBLISH_MIN_GAP if self._dirty else PUBLISH_PERIOD):
            return
        self._dirty = False
        self._last_published = now
        msg = DiagnosticArray(status=[self.status()])
        msg.header.stamp = self.stamp()
        with contextlib.suppress(Exception):  # the node or its context is gone: nothing to tell
            self.diag_pub.publish(msg)
