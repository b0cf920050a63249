# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""One ``/clock`` reader for all sim-time nodes of an in-process graph.

Under ``use_sim_time`` rclpy gives every node its own time source: a best-effort
``/clock`` subscription whose callback deserializes the message and sets that
node's clock. In one process that is one executor callback per node and
``/clock`` message (measured: four nodes add about 80 us per speed-loop tick,
up to 10 % of the lockstep graph's time). :func:`share_clock_subscription`
replaces them with one raw subscription (same topic and QoS) whose callback
reads the 8 bytes of sim time and sets every node's clock: the same times, one
callback, no message object (about 25 us per tick). Node processes keep
rclpy's own (one per process).

Details: docs/nodes.md.
"""

from collections.abc import Callable, Sequence
from typing import Any

from rclpy.node import Node

from halfev_ros.io.cdr.message import clock_time_ns


def _time_source(node: Node) -> Any:
    ts = getattr(node, "_time_source", None)
    if ts is None or not hasattr(ts, "_clock_sub") or not hasattr(ts, "_last_time_set"):
        return None
    return ts


def share_clock_subscription(nodes: Sequence[Node]) -> int:
    """Read ``/clock`` once for every node of ``nodes`` with sim time active (on the first
    one); returns how many of rclpy's subscriptions were replaced (0: nothing changed)."""
    from rclpy.clock_type import ClockType
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rclpy.time import Time
    from rosgraph_msgs.msg import Clock
    active = [(n, _time_source(n)) for n in nodes]
    active = [(n, ts) for n, ts in active if ts is not None and ts.ros_time_is_active
              and ts._clock_sub is not None]
    if not active:
        return 0
    sources = [ts for _, ts in active]
    clocks: list[Any] = [n.get_clock() for n, _ in active]   # ROSClocks under sim time

    def on_clock(data: Any) -> None:
        if len(data) < 12:
            return   # not a Clock message: the clocks keep their time
        now = Time(nanoseconds=clock_time_ns(data), clock_type=ClockType.ROS_TIME)
        for ts in sources:
            ts._last_time_set = now   # what rclpy gives a clock attached later
        for clock in clocks:
            clock.set_ros_time_override(now)

    for node, ts in active:
        node.destroy_subscription(ts._clock_sub)
        ts._clock_sub = None
    host = _host([n for n, _ in active])
    # rclpy's own QoS for the time source: the newest sample, best effort
    pinned = pinned_clock(host, ClockReport([n for n, _ in active], host), on_clock)
    sub = host.create_subscription(Clock, "/clock", pinned,
                                   QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT),
                                   raw=True)
    base = getattr(host, "_base_entities", None)
    if base is not None:
        base[1].append(sub)   # a managed node's cleanup keeps what its constructor made
    return len(active)


def _clock_publishers(node: Node) -> dict[bytes, str]:
    """{gid bytes: "namespace/name"} of the ``/clock`` publishers whose names are known."""
    out = {}
    for ep in node.get_publishers_info_by_topic("/clock"):
        if "_NODE_NAME_UNKNOWN_" not in ep.node_name:
            out[bytes(ep.endpoint_gid)] = f"{ep.node_namespace.rstrip('/')}/{ep.node_name}"
    return out


def pinned_clock(node: Node, report: "ClockReport", handle: Callable[[Any], None],
                 ) -> Callable[..., None]:
    """The raw ``/clock`` callback (with MessageInfo) of ``node`` that hands the bytes of
    one publisher's messages to ``handle(data)``: the first publisher that the ROS graph
    shows as a node named ``plant`` (any namespace: one plant of the graph publishes the
    clock). Any other publisher's messages are counted (``report.count("foreign",
    "/clock")``) and it is named once (``report.fault``); a message whose publisher's name
    has not reached this node yet is dropped uncounted (it is looked up again with the next
    one). Best effort: no sequence check (a missed sample is no loss)."""
    import inspect
    pin = None
    named = set()

    def callback(*args: Any) -> None:
        nonlocal pin
        data, info = args[0] if len(args) == 1 else args
        gid = bytes(info["publisher_gid"]["data"])
        if gid != pin:
            name = None if pin is not None else _clock_publishers(node).get(gid)
            if pin is None and name is None:
                return   # not named yet: decided by a later message
            if pin is not None or not name.endswith("/plant"):
                if gid not in named:
                    named.add(gid)
                    who = _clock_publishers(node).get(gid, "an unknown node")
                    report.fault(f"'/clock': rejecting messages from a second publisher, {who} "
                                 f"(gid {gid.hex()})")
                report.count("foreign", "/clock")
                return
            pin = gid
        handle(data)
    # rclpy reads the signature to hand the MessageInfo over
    callback.__signature__ = inspect.Signature([  # type: ignore[attr-defined]
        inspect.Parameter("data", inspect.Parameter.POSITIONAL_ONLY),
        inspect.Parameter("info", inspect.Parameter.POSITIONAL_ONLY)])
    return callback


class ClockReport:
    """Where the ``/clock`` reader counts a foreign clock: the first of ``nodes`` with an
    input guard at that time (its ``/diagnostics`` status then says WARN), else the log of
    ``host``."""

    def __init__(self, nodes: Sequence[Node], host: Node) -> None:
        self.nodes, self.host = nodes, host

    def _guard(self) -> Any:
        return next((getattr(n, "guard", None) for n in self.nodes
                     if getattr(n, "guard", None) is not None), None)

    def count(self, kind: str, topic: str, n: int = 1) -> None:
        """``n`` messages of ``topic`` dropped (``kind``), on the first guard."""
        guard = self._guard()
        if guard is not None:
            guard.count(kind, topic, n)

    def fault(self, text: str) -> None:
        """A fault told on the first guard (else the host's log)."""
        guard = self._guard()
        text += " (its time is not taken: the sim time stays the plant's)"
        if guard is not None:
            guard.fault(text)
        else:
            self.host.get_logger().warning(text)


def _host(nodes: Sequence[Node]) -> Node:
    """The node to carry the reader: one without a lifecycle (the recorder) if there is
    one, since a managed node's cleanup destroys what it created after its start."""
    plain = [n for n in nodes if not hasattr(n, "trigger_configure")]
    return (plain or nodes)[0]
