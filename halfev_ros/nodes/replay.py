# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Replay node: publishes a recorded bag's messages with their recorded timing.

``ros2 run halfev_ros replay --ros-args -p bag:=run1 -p rate:=2.0`` or
``halfev-replay run1 --rate 2``. Options follow ``ros2 bag play``: ``rate``,
``loop``, ``start_offset``, ``topics``/``exclude``, ``remap old:=new``.

Messages are published as the recorded CDR bytes (no deserialization) in log
time order. The message with log time ``t`` is due at wall time
``wall_start + (t - t_first - start_offset) / rate``; ``/clock`` is replayed
from the log like any other topic, so sim-time nodes follow the recording.
If the bag has no ``/clock`` (or it is excluded), ``clock_rate`` > 0 makes the
replay publish a synthesized ``/clock`` at that rate of log time.

Details: docs/nodes.md.
"""

import os
import sys
import tempfile
import time
from collections.abc import Iterable, Iterator, Sequence
from typing import Any

import rclpy
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.executors import ExternalShutdownException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from halfev_ros import contract
from halfev_ros.errors import EXIT_INTERRUPTED
from halfev_ros.io import bag
from halfev_ros.io.cdr.message import clock_bytes
from halfev_ros.nodes.parameters import fit_override

INPUT_TOPICS = tuple(t.name for t in contract.TOPICS if t.source == "driver")

_NS_PER_S = 1_000_000_000
# Longest wait [s] at the end for the subscribers to acknowledge the last messages.
DRAIN_TIMEOUT = 120.0


def is_input_topic(name: str) -> bool:
    """True for the graph's input topics (matched by base name, any namespace)."""
    return name.rsplit("/", 1)[-1] in INPUT_TOPICS


def parse_remaps(items: Iterable[str]) -> dict[str, str]:
    """``["old:=new", ...]`` to ``{old: new}``; raises ValueError naming the bad item."""
    out = {}
    for item in items:
        old, sep, new = item.partition(":=")
        if not sep or not old or not new:
            raise ValueError(f"remap {item!r}: expected old:=new")
        out[old] = new
    return out


def select_topics(available: Iterable[str], topics: Iterable[str] = (),
                  exclude: Iterable[str] = (), inputs_only: bool = False) -> list[str]:
    """Topics of ``available`` to replay, in sorted order; raises ValueError for unknown names."""
    for name in list(topics) + list(exclude):
        if name not in available:
            raise ValueError(f"topic {name!r} is not in the bag; it has: "
                             f"{', '.join(sorted(available))}")
    chosen = [t for t in sorted(available) if (not topics or t in topics) and t not in exclude]
    if inputs_only:
        chosen = [t for t in chosen if is_input_topic(t)]
    return chosen


def plan(messages: Iterable[tuple[str, int, bytes]], rate: float = 1.0,
         start_offset: float = 0.0, first_ns: int | None = None, clock_rate: float = 0.0,
         ) -> Iterator[tuple[float, str, int, bytes]]:
    """Yield ``(due_s, topic, log_time_ns, data)``: when each message is due, relative to
    the start of the replay, in wall seconds.

    :param messages: iterable of ``(topic, log_time_ns, data)`` in log-time order.
    :param rate: replay speed factor (2 plays twice as fast), > 0.
    :param start_offset: skip the first ``start_offset`` s of log time.
    :param first_ns: log time of the bag start (default: first message's).
    :param clock_rate: if > 0, interleave synthesized ``/clock`` messages every
        ``1 / clock_rate`` s of log time.
    """
    if rate <= 0:
        raise ValueError(f"rate must be > 0, got {rate}")
    base = None if first_ns is None else first_ns + int(round(start_offset * _NS_PER_S))
    clock_period = int(round(_NS_PER_S / clock_rate)) if clock_rate > 0 else 0
    next_clock = None
    for topic, t, data in messages:
        if base is None:
            base = t + int(round(start_offset * _NS_PER_S))
        if t < base:
            continue
        if clock_period:
            if next_clock is None:
                next_clock = base
            while next_clock <= t:
                yield (next_clock - base) / rate / _NS_PER_S, "/clock", next_clock, \
                    clock_bytes(next_clock)
                next_clock += clock_period
        yield (t - base) / rate / _NS_PER_S, topic, t, data


def _qos_from_profiles(profiles):
    """Publisher QoS from the recorded offered profiles (default: the lockstep QoS)."""
    p = (profiles or [{}])[0] if isinstance(profiles, list) else {}
    reliable = str(p.get("reliability", "reliable")).lower() != "best_effort"
    keep_all = str(p.get("history", "keep_all")).lower() == "keep_all"
    durability = (DurabilityPolicy.TRANSIENT_LOCAL
                  if str(p.get("durability", "")).lower() == "transient_local"
                  else DurabilityPolicy.VOLATILE)
    return QoSProfile(
        history=HistoryPolicy.KEEP_ALL if keep_all else HistoryPolicy.KEEP_LAST,
        depth=max(1, int(p.get("depth", 1000) or 1000)),
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=durability)


class Replay(Node):
    """Publish a bag's messages with their recorded timing; see the module docstring."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("replay", **kwargs)

        def d(name, default, text, **kw):
            fit_override(self, name, default)  # -p rate:=2 is a double too
            self.declare_parameter(name, default, ParameterDescriptor(description=text, **kw))

        positive = [FloatingPointRange(from_value=1e-6, to_value=1e6, step=0.0)]
        d("bag", "", "bag directory to replay (required)")
        d("rate", 1.0, "replay speed factor, 2.0 plays twice as fast",
          floating_point_range=positive)
        d("loop", False, "start again at the end of the bag")
        d("start_offset", 0.0, "skip this much log time at the start, s",
          floating_point_range=[FloatingPointRange(from_value=0.0, to_value=1e9, step=0.0)])
        d("topics", [""], "topics to replay (default: all)")
        d("exclude", [""], "topics not to replay")
        d("remap", [""], "old:=new topic renames applied to the recorded names")
        d("inputs_only", False, f"replay only the graph inputs ({', '.join(INPUT_TOPICS)})")
        d("clock_rate", 0.0, "synthesize /clock at this rate of log time, Hz, when the "
          "replayed topics have no /clock (0: off)",
          floating_point_range=[FloatingPointRange(from_value=0.0, to_value=1e6, step=0.0)])
        d("wait_for_subscribers", 0.0, "wait up to this long, s, until every publisher has a "
          "subscriber before starting (0: start at once; a subscriber discovered later misses "
          "the first messages)",
          floating_point_range=[FloatingPointRange(from_value=0.0, to_value=3600.0, step=0.0)])
        d("subscribers", 1, "with wait_for_subscribers: the subscribers each replayed topic "
          "must have before the replay starts (into a lockstep graph with a recorder: 2, the "
          "graph's reader and the recorder)",
          integer_range=[IntegerRange(from_value=1, to_value=64, step=1)])

        def get(name):
            return self.get_parameter(name).value

        self.bag_path = get("bag")
        if not self.bag_path:
            raise ValueError("parameter 'bag' is required: the bag directory to replay")
        self.rate = float(get("rate"))
        self.loop = bool(get("loop"))
        self.start_offset = float(get("start_offset"))
        self.wait_for_subscribers = float(get("wait_for_subscribers"))
        self.subscribers = int(get("subscribers"))
        remaps = parse_remaps([r for r in get("remap") or [] if r])
        data = bag.info(self.bag_path)
        self.first_ns = data["start_ns"]
        length = (data["end_ns"] - data["start_ns"]) / _NS_PER_S
        if self.start_offset > length:
            raise ValueError(f"start_offset {self.start_offset:g} s is past the end of bag "
                             f"{self.bag_path!r} ({length:.3f} s of log time)")
        types = {t["name"]: t["type"] for t in data["topics"]}
        qos = {t["name"]: t.get("offered_qos_profiles") for t in data["topics"]}
        self.topics = select_topics(types, [t for t in get("topics") or [] if t],
                                    [t for t in get("exclude") or [] if t],
                                    bool(get("inputs_only")))
        if not self.topics:
            raise ValueError(f"no topics of bag {self.bag_path!r} are selected for replay")
        self.clock_rate = float(get("clock_rate")) if "/clock" not in self.topics else 0.0
        self._pubs: dict[str, Any] = {}
        for name in self.topics:
            out = remaps.get(name, name)
            self._pubs[name] = self.create_publisher(contract.msg_class(types[name]), out,
                                                     _qos_from_profiles(qos.get(name)))
        if self.clock_rate > 0:
            from rosgraph_msgs.msg import Clock
            self._pubs["/clock"] = self.create_publisher(
                Clock, remaps.get("/clock", "/clock"), _qos_from_profiles(None))
        self.published = 0
        self.get_logger().info(
            f"replaying {len(self.topics)} topics of {self.bag_path} at rate {self.rate}"
            + (", looping" if self.loop else ""))

    def plan(self) -> Iterator[tuple[float, str, int, bytes]]:
        """The bag's messages, each with the time it is due (:func:`plan`)."""
        """The replay schedule of one pass: ``(due_s, topic, log_time_ns, data)`` tuples."""
        raw = ((topic, t, d) for topic, _, t, d in bag.read_raw(self.bag_path, self.topics))
        return plan(raw, self.rate, self.start_offset, self.first_ns, self.clock_rate)

    def _wait_subscribers(self):
        deadline = time.monotonic() + self.wait_for_subscribers
        while time.monotonic() < deadline and self.context.ok():
            if all(p.get_subscription_count() >= self.subscribers for p in self._pubs.values()):
                return
            time.sleep(0.02)
        missing = [p.topic_name for p in self._pubs.values()
                   if p.get_subscription_count() < self.subscribers]
        if missing:
            self.get_logger().warning(f"starting without subscribers on {', '.join(missing)}")

    def _publish(self, pub, data):
        # A full KEEP_ALL history makes publish fail after the middleware's blocking time:
        # retry rather than drop, as the recording had no gaps either.
        while True:
            try:
                pub.publish(data)
                return
            except _rclpy.RCLError:
                if not self.context.ok():
                    return  # interrupted: run() sees the context and stops
                time.sleep(0.001)

    def run(self) -> int:
        """Replay (blocking) until the end of the bag, or forever with ``loop``; returns the
        number of messages published. Stops early when the context is shut down."""
        if self.wait_for_subscribers > 0:
            self._wait_subscribers()
        while self.context.ok():
            start = time.monotonic()
            for due, topic, _, data in self.plan():
                if not self.context.ok():
                    return self.published
                delay = start + due - time.monotonic()
                # Sleep only when it is worth it; messages closer than 0.5 ms go out at once.
                while delay > 0.0005:
                    time.sleep(min(delay, 0.1))
                    if not self.context.ok():
                        return self.published
                    delay = start + due - time.monotonic()
                self._publish(self._pubs[topic], data)
                self.published += 1
            if not self.loop:
                break
        self._drain()
        return self.published

    def _drain(self):
        """Wait (at most DRAIN_TIMEOUT) until every subscriber has acknowledged every
        message: a reliable message still on its way when the replay exits would be lost to
        a slow reader, e.g. a lockstep graph driven by the replay."""
        from rclpy.duration import Duration
        end = time.monotonic() + DRAIN_TIMEOUT
        for pub in self._pubs.values():
            left = max(end - time.monotonic(), 0.0)
            if self.context.ok() and not pub.wait_for_all_acked(Duration(seconds=left)):
                self.get_logger().warning(
                    f"{pub.topic_name}: not every subscriber acknowledged every message within "
                    f"{DRAIN_TIMEOUT:g} s; a slow one may miss the last messages")


def run_replay(param_overrides: Sequence[Any] | None = None,
               args: Sequence[str] | None = None) -> int:
    """Run the replay node until its log is played; returns the exit status: 0, 2 for a bad
    parameter or bag, 130 when interrupted (Ctrl-C)."""
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    os.environ.setdefault("ROS_HOME", os.path.join(tempfile.gettempdir(), "halfev_ros_home"))
    rclpy.init(args=None if args is None else list(args))
    node = None
    signalled = False
    try:
        node = Replay(parameter_overrides=param_overrides or [])
        node.run()
    except (ValueError, bag.BagError, InvalidParameterTypeException,
            InvalidParameterValueException) as exc:
        print(f"replay: {exc}", file=sys.stderr)
        return 2
    except (KeyboardInterrupt, ExternalShutdownException):
        signalled = True  # Python's own SIGINT handler, or rclpy's, ended the run
    finally:
        interrupted = signalled or not rclpy.ok()
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    # after the shutdown the ROS logger has no /rosout: plain lines
    published = node.published if node is not None else 0
    if interrupted:
        print(f"replay: interrupted after {published} messages", file=sys.stderr)
        return EXIT_INTERRUPTED
    print(f"replay: published {published} messages")
    return 0


def main(args: Sequence[str] | None = None) -> int:
    """``ros2 run halfev_ros replay --ros-args -p bag:=DIR ...``"""
    return run_replay(args=args)


if __name__ == "__main__":
    sys.exit(main())
