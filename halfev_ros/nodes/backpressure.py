# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Back-pressure on the tick topics: a publish that finds a reader's queue full waits.

Every tick topic is reliable with KEEP_ALL history, so a writer keeps each
message until every matched reader has acknowledged it. A reader that stalls
(a stopped process, a flooded or busy node) fills the writer's history; the
middleware then blocks the publish for a while and reports ``Failed to
publish``. The node does not crash: it retries the same message, so the run
waits for the reader (lockstep stays bit-identical). After ``WARN_AFTER``
seconds it logs who it waits for, and past ``output_timeout`` seconds the run
stops with an error naming the topic and its readers.
"""

import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.publisher import Publisher

from halfev_ros.nodes import tap

if TYPE_CHECKING:
    from halfev_ros.config.params import Spec
    from halfev_ros.nodes.base import HalfevNode

WARN_AFTER = 2.0      # s of waiting before the first "waiting for" message
WARN_PERIOD = 5.0     # s between two such messages
RETRY_SLEEP = 0.001   # s between two attempts when the middleware does not block itself


def output_timeout_spec() -> "Spec":
    from halfev_ros.config.params import Spec
    return Spec(float, 10.0, "s", "Longest wall-time wait for the readers of an output whose "
                "queue is full (a stalled reader) before the run stops", positive=True,
                max=3600.0)


def readers(node: Node, topic: str) -> list[str]:
    """"namespace/name" of the readers of ``topic`` in the graph now."""
    full = node.resolve_topic_name(topic)
    names = set()
    for ep in node.get_subscriptions_info_by_topic(full):
        if "_NODE_NAME_UNKNOWN_" in ep.node_name:   # its node name has not reached us
            names.add(f"a node of unknown name (gid {bytes(ep.endpoint_gid).hex()})")
        else:
            names.add(f"{ep.node_namespace.rstrip('/')}/{ep.node_name}")
    return sorted(names)


def named_readers(node: Node, topic: str, tries: int = 10, pause: float = 0.1) -> list[str]:
    """:func:`readers`, looked up again for a moment while a name has not reached us."""
    who = readers(node, topic)
    for _ in range(tries):
        if not any(name.startswith("a node of unknown name") for name in who):
            break
        time.sleep(pause)
        who = readers(node, topic)
    return who


def raw_publish(publisher: Publisher) -> Callable[[Any], None]:
    """A function publishing serialized bytes on ``publisher`` with the least Python overhead.

    ``Publisher.publish`` type-checks every call; the graph's hot path only
    sends bytes, so it calls the handle's ``publish_raw`` directly where this
    rclpy has it (nodes are destroyed only after spinning has stopped).
    """
    handle = getattr(publisher, "handle", None)
    fast = getattr(handle, "publish_raw", None)
    return fast if callable(fast) else publisher.publish


def held_publish(node: "HalfevNode", publisher: Publisher, topic: str,
                 ) -> Callable[[Any], None]:
    """A raw publish function for ``publisher`` (topic ``topic`` of ``node``) that waits for a
    stalled reader instead of raising (see the module docstring)."""
    fast = raw_publish(publisher)

    def publish(data: Any) -> None:
        try:
            fast(data)
        except _rclpy.RCLError:
            wait_and_publish(node, fast, topic, data)
    sink = tap.sink_for(publisher.topic_name)
    if sink is None:
        return publish

    def tapped(data: Any) -> None:   # a live view in this process (nodes.tap)
        publish(data)
        sink(data)
    return tapped


def wait_and_publish(node: "HalfevNode", fast: Callable[[Any], None], topic: str, data: Any,
                     ) -> None:
    """Retry ``fast(data)`` until it goes out, the node stops or ``output_timeout`` passes."""
    t0 = time.monotonic()
    next_warning = t0 + WARN_AFTER
    limit = node.values.get("output_timeout", 10.0)
    while True:
        if node.finished or not node.context.ok():
            return
        now = time.monotonic()
        if now - t0 > limit:
            who = named_readers(node, topic)
            node.fail(f"'{topic}': a reader stalled for more than {limit:g} s (output_timeout); "
                      f"readers of the topic: {', '.join(who) or 'none'}; the run is stopped")
            return
        if now >= next_warning:
            who = readers(node, topic)
            node.get_logger().warning(f"'{topic}': waiting for a stalled reader for "
                                      f"{now - t0:.1f} s (readers: {', '.join(who)}); "
                                      f"stopping after {limit:g} s")
            node.guard.mark()
            next_warning = now + WARN_PERIOD
        try:
            fast(data)
        except _rclpy.RCLError:
            time.sleep(RETRY_SLEEP)
            continue
        node.guard.count("held_back", topic)
        if now - t0 > WARN_AFTER:
            node.get_logger().info(f"'{topic}': the reader caught up after {now - t0:.1f} s")
        return
