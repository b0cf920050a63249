"""Recorder node: writes the graph's topics to a rosbag2 MCAP bag, stamped in sim time.

Run with ``ros2 run halfev_ros recorder --ros-args -r __ns:=/ev -p output:=run1``.

Subscriptions are raw (the hot path never deserializes) and reliable with
KEEP_ALL history, the contract's lockstep rule, so the publishers wait for the
recorder instead of losing messages.

Log times (the contract's topics carry no header stamp):

* tick topics (``contract.TICK_LOOP``, matched by name under the node's
  namespace): the n-th message (n from 0) is stamped
  ``start_time + n / rate`` with ``rate`` the current or speed loop rate;
* ``/clock``: its own time (the only topic that is decoded, 8 bytes);
* any other topic: the latest ``/clock`` time received (``start_time`` before
  the first one).

On SIGINT/SIGTERM, or :meth:`Recorder.close` when run in-process, the bag is
finished (summary, indexes, metadata.yaml) and received/written counts are
logged per topic.
"""

import collections
import os
import re
import sys
import tempfile
import threading
import time

import rclpy
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from halfev_ros.io import bag
from halfev_ros import contract
from halfev_ros.io.cdr import clock_time_ns

# The contract's lockstep QoS: nothing may be dropped between producer and recorder.
LOCKSTEP_QOS = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.VOLATILE)

_NS_PER_S = 1_000_000_000


def _contract_type(base_name):
    topic = contract.TOPIC_BY_NAME.get(base_name)
    return topic.type if topic else None


class _TopicStats:
    __slots__ = ("name", "type", "cid", "received", "lost")

    def __init__(self, name, type_name, cid):
        self.name, self.type, self.cid = name, type_name, cid
        self.received = 0
        self.lost = 0


class Recorder(Node):
    """Record topics to ``output`` (a new bag directory); see the module docstring."""

    def __init__(self, **kwargs):
        super().__init__("recorder", **kwargs)
        self._declare()
        p = self._params()
        self._start_ns = int(round(p["start_time"] * _NS_PER_S))
        self._rates = {"current": p["current_loop_rate"], "speed": p["speed_loop_rate"]}
        custom = {
            "halfev.current_loop_rate": repr(p["current_loop_rate"]),
            "halfev.speed_loop_rate": repr(p["speed_loop_rate"]),
            "halfev.start_time": repr(p["start_time"]),
            "halfev.namespace": self.get_namespace(),
            "halfev.log_time": "sim time: tick topics by tick count, /clock by its time, "
                               "others by latest /clock",
        }
        if p["scenario_name"]:
            custom[bag.SCENARIO_NAME_KEY] = p["scenario_name"]
        if p["scenario_text"]:
            custom[bag.SCENARIO_TEXT_KEY] = p["scenario_text"]
        for item in p["custom_data"]:
            key, sep, value = item.partition("=")
            if not sep or not key:
                raise ValueError(
                    f"parameter 'custom_data': expected 'key=value' items, got {item!r}")
            custom[key] = value
        self._regex = re.compile(p["regex"]) if p["regex"] else None
        self._writer = bag.BagWriter(p["output"], compression=p["compression"],
                                     chunk_size=p["chunk_size"],
                                     chunk_interval=p["chunk_interval"], metadata=custom)
        self._clock_ns = self._start_ns
        self._topics = {}        # resolved name -> _TopicStats
        self._subs = []
        self._pending = []       # requested names whose type is not known yet
        self._closed = False
        self._final_counts = {}
        self._lock = threading.Lock()
        self._queue = collections.deque()
        self._thread = None
        self._stop = threading.Event()
        self._last_backlog_warning = 0.0
        self._backlog_limit = int(p["backlog_warning"])
        if p["writer_thread"]:
            self._thread = threading.Thread(target=self._writer_loop, name="bag_writer",
                                            daemon=True)
            self._thread.start()

        requested = (list(p["topics"]) if p["topics"]
                     else [t.name for t in contract.TOPICS + contract.EVENT_TOPICS])
        for name in requested:
            self._subscribe(name, None)
        self._timer = self.create_timer(min(0.1, p["chunk_interval"] / 2), self._on_timer)
        self._rescan_period = p["rescan_period"]
        self._last_scan = 0.0
        if self._regex or self._pending:
            self._scan_graph()
        self.get_logger().info(
            f"recording {len(self._topics)} topics to {self._writer.path} "
            f"({p['compression']}, {'writer thread' if self._thread else 'in node thread'})"
            + (f", regex {p['regex']!r}" if self._regex else ""))

    # -- parameters -----------------------------------------------------------
    def _declare(self):
        def d(name, default, text, **kw):
            self.declare_parameter(name, default, ParameterDescriptor(description=text, **kw))

        def rate(lo, hi):
            return [FloatingPointRange(from_value=lo, to_value=hi, step=0.0)]

        d("output", "", "bag directory to create (required; must not exist or be empty)")
        d("topics", [""], "topics to record (relative names are under the node namespace); "
          "empty: every contract topic plus /clock")
        d("regex", "", "also record every topic in the graph whose resolved name matches "
          "this Python regex (graph re-scanned every rescan_period)")
        d("compression", "zstd", "MCAP chunk compression: zstd, lz4 or none")
        d("current_loop_rate", 10000.0, "current loop rate, Hz (stamps current-loop tick topics)",
          floating_point_range=rate(1.0, 1e7))
        d("speed_loop_rate", 1000.0, "speed loop rate, Hz (stamps speed-loop tick topics)",
          floating_point_range=rate(1.0, 1e7))
        d("start_time", 0.0, "sim time of the first tick, s", floating_point_range=rate(0.0, 1e9))
        d("scenario_name", "", "scenario name stored in the bag's custom_data")
        d("scenario_text", "", "scenario + params YAML text stored in the bag's custom_data")
        d("custom_data", [""], "extra custom_data entries as key=value strings")
        d("chunk_size", bag.DEFAULT_CHUNK_SIZE, "close an MCAP chunk at this size, bytes",
          integer_range=[IntegerRange(from_value=1024, to_value=1 << 30, step=0)])
        d("chunk_interval", bag.DEFAULT_CHUNK_INTERVAL,
          "close an MCAP chunk at least this often (log or wall time), s; bounds the loss "
          "of a killed recorder", floating_point_range=rate(0.001, 60.0))
        d("writer_thread", False, "write the file from a separate thread instead of the "
          "subscription callbacks")
        d("rescan_period", 1.0, "graph scan period for regex and not-yet-typed topics, s",
          floating_point_range=rate(0.01, 3600.0))
        d("backlog_warning", 50000, "warn when this many messages wait for the writer thread",
          integer_range=[IntegerRange(from_value=1, to_value=1 << 30, step=0)])

    def _params(self):
        names = ("output", "topics", "regex", "compression", "current_loop_rate",
                 "speed_loop_rate", "start_time", "scenario_name", "scenario_text",
                 "custom_data", "chunk_size", "chunk_interval", "writer_thread",
                 "rescan_period", "backlog_warning")
        p = {n: self.get_parameter(n).value for n in names}
        p["topics"] = [t for t in (p["topics"] or []) if t]
        p["custom_data"] = [t for t in (p["custom_data"] or []) if t]
        if not p["output"]:
            raise ValueError("parameter 'output' is required: the bag directory to create, "
                             "e.g. --ros-args -p output:=run1")
        if p["compression"] not in bag.COMPRESSIONS:
            raise ValueError(f"parameter 'compression' must be one of "
                             f"{', '.join(bag.COMPRESSIONS)}, got {p['compression']!r}")
        if p["regex"]:
            try:
                re.compile(p["regex"])
            except re.error as exc:
                raise ValueError(f"parameter 'regex' is not a valid regex: {exc}") from None
        return p

    # -- subscriptions --------------------------------------------------------
    def _base_name(self, resolved):
        ns = self.get_namespace().rstrip("/")
        if resolved == "/clock":
            return "/clock"
        if ns and resolved.startswith(ns + "/"):
            return resolved[len(ns) + 1:]
        if not ns:
            return resolved.lstrip("/")
        return None

    def _subscribe(self, name, type_name):
        resolved = self.resolve_topic_name(name)
        if resolved in self._topics:
            return
        base = self._base_name(resolved)
        type_name = type_name or (_contract_type(base) if base else None)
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
        cid = self._writer.add_topic(resolved, type_name)
        stats = _TopicStats(resolved, type_name, cid)
        self._topics[resolved] = stats
        if base == "/clock":
            callback = self._clock_callback(stats)
        elif base in contract.TICK_LOOP:
            callback = self._tick_callback(stats, self._rates[contract.TICK_LOOP[base]])
        else:
            callback = self._latest_clock_callback(stats)

        def on_lost(info, stats=stats):
            stats.lost += info.total_count_change
            self.get_logger().warning(
                f"{stats.name}: middleware reports {info.total_count_change} lost messages "
                f"({stats.lost} in total)")

        events = SubscriptionEventCallbacks(message_lost=on_lost)
        self._subs.append(self.create_subscription(
            msg_type, resolved, callback, LOCKSTEP_QOS, raw=True, event_callbacks=events))

    def _sink(self):
        """Per-message write ``f(cid, t, data)``: straight into the file, or to the queue."""
        if self._thread is None:
            return self._writer.fast_writer()
        append = self._queue.append
        return lambda cid, t, data: append((cid, t, data))

    def _tick_callback(self, stats, rate):
        start, period = self._start_ns, _NS_PER_S / rate
        write, cid = self._sink(), stats.cid

        def callback(data):
            if self._closed:
                return
            n = stats.received
            stats.received = n + 1
            write(cid, start + int(round(n * period)), data)
        return callback

    def _clock_callback(self, stats):
        write, cid = self._sink(), stats.cid

        def callback(data):
            if self._closed:
                return
            stats.received += 1
            t = clock_time_ns(data)
            self._clock_ns = t
            write(cid, t, data)
        return callback

    def _latest_clock_callback(self, stats):
        write, cid = self._sink(), stats.cid

        def callback(data):
            if self._closed:
                return
            stats.received += 1
            write(cid, self._clock_ns, data)
        return callback

    def _scan_graph(self):
        self._last_scan = time.monotonic()
        graph = dict(self.get_topic_names_and_types())
        for name in list(self._pending):
            resolved = self.resolve_topic_name(name)
            types = graph.get(resolved)
            if types:
                self._pending.remove(name)
                self._subscribe(name, types[0])
        if self._regex:
            for resolved, types in sorted(graph.items()):
                if resolved not in self._topics and self._regex.search(resolved) and types:
                    self._subscribe(resolved, types[0])
                    self.get_logger().info(f"recording discovered topic {resolved} ({types[0]})")

    # -- writing ----------------------------------------------------------------
    def _writer_loop(self):
        q = self._queue
        write = self._writer.fast_writer()
        while True:
            try:
                cid, t, data = q.popleft()
            except IndexError:
                if self._stop.is_set():
                    return
                self._writer.flush_if_due()
                time.sleep(0.0005)
                continue
            write(cid, t, data)

    def _on_timer(self):
        if self._closed:
            return
        if self._thread is None:
            self._writer.flush_if_due()
        else:
            backlog = len(self._queue)
            now = time.monotonic()
            if backlog > self._backlog_limit and now - self._last_backlog_warning > 5.0:
                self._last_backlog_warning = now
                self.get_logger().warning(f"bag writer is {backlog} messages behind; "
                                          "they are queued in memory, not dropped")
        if (self._regex or self._pending) and \
                time.monotonic() - self._last_scan >= self._rescan_period:
            self._scan_graph()

    # -- results ----------------------------------------------------------------
    @property
    def bag_path(self):
        """The bag directory being written."""
        return self._writer.path

    def stats(self):
        """``{topic: {"received", "written", "lost", "type"}}`` so far."""
        written = self._final_counts if self._closed else self._writer.counts()
        return {name: {"type": s.type, "received": s.received, "written": written.get(name, 0),
                       "lost": s.lost} for name, s in self._topics.items()}

    def close(self):
        """Stop recording, finish the bag (summary and metadata) and log the counts."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
        if self._thread is not None:
            self._stop.set()
            self._thread.join()
        self._final_counts = self._writer.counts()
        self._writer.close()
        # After a signal the context is gone and rosout cannot publish: log to the
        # console under a name that is not routed to rosout.
        log = self.get_logger() if self.context.ok() else \
            rclpy.logging.get_logger(self.get_logger().name + "_summary")
        total_r = total_w = 0
        for name, s in sorted(self.stats().items()):
            total_r += s["received"]
            total_w += s["written"]
            line = f"{name}: received {s['received']}, written {s['written']}"
            if s["lost"]:
                line += f", lost in middleware {s['lost']}"
            # rclpy allows one severity per call site: separate calls for the two cases
            if s["received"] != s["written"] or s["lost"]:
                log.warning(line)
            else:
                log.info(line)
        log.info(f"bag {self._writer.path} closed: {total_w} of {total_r} received messages "
                 "written")
        if self._pending:
            log.warning("never recorded (type unknown, topic not seen): "
                        + ", ".join(self._pending))


def main(args=None):
    # Keep DDS traffic on this machine and ROS logs out of the home directory unless told.
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    os.environ.setdefault("ROS_HOME", os.path.join(tempfile.gettempdir(), "halfev_ros_home"))
    rclpy.init(args=args)
    try:
        node = Recorder()
    except (ValueError, OSError, bag.BagError) as exc:
        # User errors (bad parameters, existing output): a message, not a traceback.
        rclpy.logging.get_logger("recorder").error(str(exc))
        rclpy.try_shutdown()
        return 1
    from rclpy.experimental import EventsExecutor
    executor = EventsExecutor()
    executor.add_node(node)
    try:
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.close()
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
