# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The recorder node: subscriptions, graph scans, the bag's summary (see the package)."""

import contextlib
import json
import os
import re
import sys
import tempfile
import threading
import time
from collections.abc import Collection, Sequence
from typing import Any

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

import halfev_ros.nodes.recorder.params as recorder_params
from halfev_ros import contract
from halfev_ros.io import bag
from halfev_ros.io.cdr.message import clock_time_ns
from halfev_ros.nodes import run_end
from halfev_ros.nodes.pinning import (
    OwnNodes,
    ProducerPins,
    diagnostics_claims,
    parameter_event_claims,
)
from halfev_ros.nodes.recorder.stamping import (
    CLOCK_BYTES,
    NS_PER_S,
    DropCounts,
    SimClock,
    TopicStats,
    arrival_callback,
    clock_callback,
    tick_callback,
)
from halfev_ros.nodes.recorder.tapbuffer import TapBuffer
from halfev_ros.nodes.recorder.writing import BagSink

# The contract's lockstep QoS: nothing may be dropped between producer and recorder.
LOCKSTEP_QOS = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.VOLATILE)


# Graph topics outside the contract that the recorder takes by default: the parameter events
# of this vehicle's nodes (run-time gain changes), with the QoS rclpy publishes them with.
PARAMETER_EVENTS = bag.PARAMETER_EVENTS
DIAGNOSTICS = "/diagnostics"
GRAPH_TOPICS = {PARAMETER_EVENTS: ("rcl_interfaces/msg/ParameterEvent",
                                   (bag.qos_profile(history="keep_last", depth=1000),))}


def _contract_type(base_name):
    topic = contract.TOPIC_BY_NAME.get(base_name)
    return topic.type if topic else None


class Recorder(Node):
    """Record topics to ``output`` (a new bag directory); see the package docstring.

    ``tap_topics``: resolved names of tick topics that nodes of this process publish; the
    recorder takes them from their publish calls as a :class:`halfev_ros.nodes.tap.Tap`
    (install it before the nodes are configured) instead of DDS readers, each message as
    published, stamped and counted the same way (a DDS reader costs its writer about
    15 us a message). The other topics come through DDS subscriptions.
    """

    def __init__(self, *, tap_topics: Collection[str] = (), **kwargs: Any) -> None:
        super().__init__("recorder", **kwargs)
        self._tap_topics = frozenset(tap_topics)
        self._tap_sinks: dict[str, Any] = {}   # resolved name -> its callback (tapped topics)
        self._tap_buffers: dict[str, TapBuffer] = {}   # those held for batch writes
        self._tap_wall = time.monotonic()      # the last flush of the buffers
        self.tapped: set[str] = set()          # the tapped topics a publish function feeds
        recorder_params.declare(self)
        p = recorder_params.read(self)
        self._start_ns = int(round(p["start_time"] * NS_PER_S))
        self._rates = {"current": p["current_loop_rate"], "speed": p["speed_loop_rate"]}
        custom = recorder_params.custom_data(p, self.get_namespace())
        self._regex = re.compile(p["regex"]) if p["regex"] else None
        self._writer = bag.BagWriter(p["output"], compression=p["compression"],
                                     chunk_size=p["chunk_size"],
                                     chunk_interval=p["chunk_interval"], metadata=custom)
        self.exit_code = 0       # 2 once a storage error stopped the recording
        self.failure: str | None = None      # its message
        self._sim_clock = SimClock(self._start_ns)
        self._log_time, self._pace = p["log_time"], p["rate"]
        # tick topics only from their producer (a foreign publisher's messages are not logged)
        self.drops = DropCounts(self.get_logger())
        self._pins = ProducerPins(self, False, self.drops, validity=False)
        self._bases: dict[str, str] = {}      # resolved name -> name under the namespace
        self._topics: dict[str, TopicStats] = {}   # resolved name -> its counts
        self._subs: list[Any] = []
        self._own: dict[str, OwnNodes] = {}   # resolved name -> /parameter_events, /diagnostics
        self._pending: list[str] = []         # requested names whose type is not known yet
        self.closed = False
        self._final_counts: dict[str, int] = {}
        self._lock = threading.Lock()
        self._sink = BagSink(self._writer, p["writer_thread"], p["backlog_warning"],
                             self.get_logger())
        requested = (list(p["topics"]) if p["topics"]
                     else [t.name for t in contract.TOPICS + contract.EVENT_TOPICS]
                     + [PARAMETER_EVENTS])
        for name in requested:
            self._subscribe(name, None)
        # the default list takes an optional topic (traction_ref) once its publisher appears:
        # a recorder started by hand knows nothing of the graph's options
        self._optional = [] if p["topics"] else [t.name for t in contract.OPTIONAL_TOPICS]
        for name in [n for n in self._optional if self.resolve_topic_name(n) in self._tap_topics]:
            self._optional.remove(name)   # a node of this process publishes it: taken now
            self._subscribe(name, None)
        # steady clock: under use_sim_time the node clock stops with the plant, and chunks
        # must still close (bounded loss of a killed recorder) and the graph be re-scanned
        self._timer = self.create_timer(min(0.1, p["chunk_interval"] / 2), self._on_timer,
                                        clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.run_ended = False
        self._run_end_watch = (run_end.RunEndWatch(self, self._on_run_end)
                               if p["exit_on_run_end"] else None)
        self._rescan_period = p["rescan_period"]
        self._last_scan = 0.0
        if self._regex or self._pending or self._optional:
            self._scan_graph()
        self.get_logger().info(
            f"recording {len(self._topics)} topics to {self._writer.path} "
            f"({p['compression']}, "
            f"{'writer thread' if self._sink.thread else 'in node thread'})"
            + (f", regex {p['regex']!r}" if self._regex else ""))

    # -- subscriptions --------------------------------------------------------
    def _base_name(self, resolved):
        ns = self.get_namespace().rstrip("/")
        if resolved in contract.TOPIC_BY_NAME:
            return resolved   # an absolute name of the contract: /clock, /diagnostics
        if ns and resolved.startswith(ns + "/"):
            return resolved[len(ns) + 1:]
        if not ns:
            return resolved.lstrip("/")
        return None

    def _callback(self, base, stats):
        """The subscription callback of a topic: its log-time rule (see the package)."""
        write = self._sink.write_function()
        if stats.name in (PARAMETER_EVENTS, DIAGNOSTICS):
            return self._own_nodes_callback(stats, write)
        if base == "/clock":   # (pinned to its producer like the tick topics)
            return clock_callback(self, stats, write, self._sim_clock, sets_clock=True)
        if base in contract.TICK_LOOP:
            if self._log_time == "arrival":
                return arrival_callback(self, stats, write, self._sim_clock, self._pace)
            rate = self._rates[contract.TICK_LOOP[base]]
            return tick_callback(self, stats, write, self._start_ns, rate)
        return clock_callback(self, stats, write, self._sim_clock)

    def _own_nodes_callback(self, stats, write):
        """``/parameter_events`` and ``/diagnostics``: only the messages of this graph's own
        nodes, each speaking for its publisher (:class:`OwnNodes`), at the latest ``/clock``
        time of their arrival; ``/parameter_events`` of the nodes directly in this
        namespace (other vehicles' are passed over, ``other_nodes``), each at its stamp when
        that is a sim time up to the arrival's (the sim time the node changed the parameter:
        the same as the bag's ``halfev.parameter_changes``; the plant's stamps are wall time)."""
        clock, cid = self._sim_clock, stats.cid
        events = stats.name == PARAMETER_EVENTS

        def handle(data, t_ns):
            if self.closed:
                return
            stats.received += 1
            if events:
                # a ParameterEvent starts with its stamp, laid out as a Clock message
                stamp = clock_time_ns(data) if len(data) >= CLOCK_BYTES else None
                if stamp is not None and 0 <= stamp <= t_ns:
                    t_ns = stamp
            write(cid, t_ns, data)
        skip = None
        claims = diagnostics_claims
        if events:
            namespace = self.get_namespace()
            claims = parameter_event_claims

            def skip(node):
                return (node.rsplit("/", 1)[0] or "/") != namespace
        own = OwnNodes(self, stats.name, self.drops, claims, handle, lambda: clock.ns, skip)
        self._own[stats.name] = own
        return own.callback

    def _subscribe(self, name, type_name):
        resolved = self.resolve_topic_name(name)
        if resolved in self._topics:
            return
        base = self._base_name(resolved)
        graph_type, qos = GRAPH_TOPICS.get(resolved, (None, None))
        type_name = type_name or (_contract_type(base) if base else None) or graph_type
        if type_name is None:
            if name not in self._pending:
                self._pending.append(name)
            return
        try:
            msg_type = contract.msg_class(type_name)
        except (ImportError, AttributeError, ValueError):
            self.get_logger().error(f"topic {resolved}: message type {type_name} is not "
                                    "installed; not recording it")
            return
        stats = TopicStats(resolved, type_name, self._writer.add_topic(resolved, type_name, qos))
        self._topics[resolved] = stats

        def on_lost(info, stats=stats):
            stats.lost += info.total_count_change
            self.get_logger().warning(
                f"{stats.name}: middleware reports {info.total_count_change} lost messages "
                f"({stats.lost} in total)")

        events = SubscriptionEventCallbacks(message_lost=on_lost)
        callback = self._callback(base, stats)
        self._bases[resolved] = base   # for stats() after the node is gone
        if resolved in self._tap_topics and base in contract.TICK_LOOP:
            # held and written in batches (tapbuffer); /clock not: each one sets the sim
            # time that stamps the topics read through DDS (/parameter_events, ...)
            if self._log_time == "count" and base != "/clock":
                buffer = TapBuffer(stats, self._start_ns, self._rates[contract.TICK_LOOP[base]],
                                   self._sink.write_batch_function(),
                                   self._sink.write_function())
                self._tap_buffers[resolved] = buffer
                callback = buffer.sink()
            self._tap_sinks[resolved] = callback   # fed by the publish calls (sink())
            return
        if base in contract.TICK_LOOP:
            callback = self._pins.callback(base, contract.TOPIC_BY_NAME[base].source, callback)
        self._subs.append(self.create_subscription(
            msg_type, resolved, callback, LOCKSTEP_QOS, raw=True, event_callbacks=events))

    # -- the tap (nodes.tap): tick topics published in this process -----------------
    def sink(self, topic: str) -> Any:
        """The callback of a tapped topic (``topic`` resolved), None for the others."""
        callback = self._tap_sinks.get(topic)
        if callback is not None:
            self.tapped.add(topic)
        return callback

    def records(self, topic: str) -> bool:
        """Whether this recorder reads ``topic`` through the tap (a reader the lockstep
        start and the controllers' activation count)."""
        return topic in self._tap_sinks

    def untapped(self) -> list[str]:
        """Tapped topics no publish function of this process feeds (nothing would record
        them): resolved names."""
        return sorted(set(self._tap_sinks) - self.tapped)

    def _scan_graph(self):
        self._last_scan = time.monotonic()
        graph = dict(self.get_topic_names_and_types())
        for name in list(self._pending):
            resolved = self.resolve_topic_name(name)
            types = graph.get(resolved)
            if types:
                self._pending.remove(name)
                self._subscribe(name, types[0])
        for name in list(self._optional):
            if graph.get(self.resolve_topic_name(name)):
                self._optional.remove(name)
                self._subscribe(name, None)
                self.get_logger().info(f"recording {self.resolve_topic_name(name)}: its "
                                       "publisher appeared (an optional topic)")
        if self._regex:
            for resolved, types in sorted(graph.items()):
                if resolved not in self._topics and self._regex.search(resolved) and types:
                    self._subscribe(resolved, types[0])
                    self.get_logger().info(f"recording discovered topic {resolved} ({types[0]})")

    def _on_timer(self):
        if self.closed:
            return
        self._flush_taps()
        if self._writer.error is not None:
            self._storage_failed(self._writer.error)
            return
        self._sink.service()
        for own in self._own.values():
            if own.held:
                own.service()
        if (self._regex or self._pending or self._optional) and \
                time.monotonic() - self._last_scan >= self._rescan_period:
            self._scan_graph()

    def _flush_taps(self):
        """Write the tapped topics' held messages (node thread)."""
        if not self._tap_buffers:
            return
        wall_start, self._tap_wall = self._tap_wall, time.monotonic()
        # an error is kept as the writer's: _storage_failed reports it
        with contextlib.suppress(bag.BagError):
            for buffer in self._tap_buffers.values():
                buffer.flush(wall_start)

    def _on_run_end(self):
        self.run_ended = True   # main() stops spinning and closes the bag

    def _storage_failed(self, exc):
        """Stop recording after a file-system error: one message, exit status 2.

        The graph sees ``exit_code`` (in one process) or the exit status and stops;
        the file keeps every chunk the OS took, for ``halfev-bag recover``.
        """
        if self.failure is not None:
            return
        self.exit_code = exc.exit_code
        self.failure = failure = (f"recording stopped: {exc}; what was written is kept, make "
                                  f"it readable with: halfev-bag recover {self._writer.path}")
        self.get_logger().error(failure)

    # -- results ----------------------------------------------------------------
    @property
    def bag_path(self) -> str:
        """The bag directory being written."""
        return self._writer.path

    def stats(self) -> dict[str, dict[str, Any]]:
        """``{topic: {"received", "written", "lost", "type"}}`` so far; tick topics also
        ``published`` (by the producer's sequence numbers) and ``foreign`` (not recorded)."""
        written = self._final_counts if self.closed else self._writer.counts()
        out = {}
        for name, s in self._topics.items():
            held = self._tap_buffers[name].held() if name in self._tap_buffers else 0
            out[name] = {"type": s.type, "received": s.received + held,
                         "written": written.get(name, 0), "lost": s.lost}
            base = self._bases.get(name)
            if name in self._tap_sinks:
                if out[name]["received"]:   # every publish call hands it on (as to a reader)
                    out[name]["published"] = out[name]["received"]
            elif base is not None and base in self._pins.first_seq:
                out[name]["published"] = (self._pins.first_seq[base] - 1 + s.received
                                          + self.drops.get("lost", base))
            foreign = ((self.drops.get("foreign", base) if base is not None else 0)
                       or self.drops.get("foreign", name))
            if foreign:
                out[name]["foreign"] = foreign
            skipped = s.skipped + (self._own[name].skipped if name in self._own else 0)
            if skipped:
                out[name]["other_nodes"] = skipped
        return out

    def close(self) -> None:
        """Stop recording, finish the bag (summary and metadata) and log the counts."""
        with self._lock:
            if self.closed:
                return
            self.closed = True
        for buffer in self._tap_buffers.values():
            buffer.close()
        self._flush_taps()
        self._sink.stop()
        self._final_counts = self._writer.counts()
        try:
            # the counts go into the bag: a reader tells a message never published (a
            # controller that dropped a stale input) from one the recording lost
            self._writer.add_metadata(bag.RECORDING_METADATA_NAME, {
                name: json.dumps({k: s[k] for k in ("received", "written", "published")
                                  if k in s}, sort_keys=True)
                for name, s in self.stats().items()})
            self._writer.close()
        except bag.BagError as exc:
            self._storage_failed(exc)
        self._final_counts = self._writer.counts()
        # After a signal the context is gone and rosout cannot publish: log to the
        # console under a name that is not routed to rosout.
        log = self.get_logger() if self.context.ok() else \
            rclpy.logging.get_logger(self.get_logger().name + "_summary")
        self._log_counts(log)

    def _log_counts(self, log):
        total_r = total_w = total_p = 0
        for name, s in sorted(self.stats().items()):
            sent = s.get("published", s["received"])
            total_r += s["received"]
            total_w += s["written"]
            total_p += sent
            line = f"{name}: received {s['received']}, written {s['written']}"
            if "published" in s:
                line += f", published {sent}"
            if s["lost"]:
                line += f", lost in middleware {s['lost']}"
            if s.get("foreign"):
                line += f", from a foreign publisher (not recorded) {s['foreign']}"
            if s.get("other_nodes"):
                line += f", of nodes outside this namespace (not recorded) {s['other_nodes']}"
            # rclpy allows one severity per call site: separate calls for the two cases
            if s["received"] != s["written"] or s["lost"] or sent != s["received"] \
                    or s.get("foreign"):
                log.warning(line)
            else:
                log.info(line)
        summary = (f"bag {self._writer.path} closed: {total_w} messages written of {total_p} "
                   f"published ({total_r} received)")
        if total_w != total_p:
            log.warning(summary)
        else:
            log.info(summary)
        if self._pending:
            log.warning("never recorded (type unknown, topic not seen): "
                        + ", ".join(self._pending))


def main(args: Sequence[str] | None = None) -> int:
    # Keep DDS traffic on this machine and ROS logs out of the home directory unless told.
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    os.environ.setdefault("ROS_HOME", os.path.join(tempfile.gettempdir(), "halfev_ros_home"))
    rclpy.init(args=None if args is None else list(args))
    try:
        node = Recorder()
    except (ValueError, OSError, bag.BagError) as exc:
        # User errors (bad parameters, existing output, storage): one line, exit status 2.
        rclpy.logging.get_logger("recorder").error(str(exc))
        rclpy.try_shutdown()
        return bag.BagError.exit_code if isinstance(exc, bag.BagError) else 2
    from rclpy.experimental import EventsExecutor
    executor = EventsExecutor()
    executor.add_node(node)
    try:
        while rclpy.ok() and node.failure is None and not node.run_ended:
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.close()
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        rclpy.try_shutdown()
    return node.exit_code


if __name__ == "__main__":
    sys.exit(main())
