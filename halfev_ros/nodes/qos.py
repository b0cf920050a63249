# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""QoS overrides: accepted on the event publishers, refused on the lockstep tick topics.

Event topics (``diagnostics``, ``faults``) are published with rclpy's QoS
overriding options, so their history, depth, reliability and durability can be
set at start-up the standard ROS 2 way::

    --ros-args -p "qos_overrides./diagnostics.publisher.reliability:=best_effort"

Details: docs/nodes.md.
"""

import copy

from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSPolicyKind,
    QoSProfile,
    ReliabilityPolicy,
)
from rclpy.qos_overriding_options import InvalidQosOverridesError, QoSOverridingOptions

from halfev_ros import contract
from halfev_ros.config import params as P

# Lockstep pairs messages by order: every tick topic is reliable and keeps all samples.
TICK_QOS = QoSProfile(depth=1000, history=HistoryPolicy.KEEP_ALL,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)
PREFIX = "qos_overrides."
# The policies an event publisher lets a start-up parameter set.
EVENT_POLICIES = (QoSPolicyKind.HISTORY, QoSPolicyKind.DEPTH, QoSPolicyKind.RELIABILITY,
                  QoSPolicyKind.DURABILITY)
# Speed-loop tick topic beside the contract's (nav_msgs/Odometry, one per speed-loop tick).
EXTRA_TICK_TOPICS = ("odom",)


def lockstep_topics() -> tuple[str, ...]:
    """Names (relative, or absolute for ``/clock``) of every topic lockstep pairs by order."""
    names = [t.name for t in contract.TOPICS + contract.OPTIONAL_TOPICS]
    names += [n for n in contract.TICK_LOOP if n not in names]
    return tuple(names) + tuple(n for n in EXTRA_TICK_TOPICS if n not in names)


def event_publisher(node: Node, msg_type: type, topic: str, qos: QoSProfile) -> Publisher:
    """``node.create_publisher`` for an event topic, its QoS open to start-up overrides.

    A policy value rclpy cannot read (``reliability:=maybe``) is a ConfigError naming the
    parameter, not a traceback. rclpy writes the overrides into the profile it is given, so
    each publisher gets its own copy (a shared module-level profile would pass one node's
    overrides on to every node created after it)."""
    options = QoSOverridingOptions(EVENT_POLICIES)
    try:
        return node.create_publisher(msg_type, topic, copy.copy(qos),
                                     qos_overriding_options=options)
    except (RuntimeError, InvalidQosOverridesError, ValueError) as exc:
        resolved = node.resolve_topic_name(topic)
        raise P.ConfigError(f"node {node.get_fully_qualified_name()}: bad QoS override "
                            f"{PREFIX}{resolved}.publisher.*: {exc}") from None


def override_topic(name: str) -> str | None:
    """The topic of a ``qos_overrides.<topic>.<publisher|subscription>[_id].<policy>``
    parameter name (None for another name)."""
    if not name.startswith(PREFIX):
        return None
    parts = name[len(PREFIX):].rsplit(".", 2)
    return parts[0] if len(parts) == 3 else None


def refuse_lockstep_qos_overrides(node: Node) -> None:
    """Raise ConfigError if a start-up ``qos_overrides.*`` parameter of ``node`` names a
    lockstep tick topic (its resolved name, or its name under the root namespace)."""
    overrides = getattr(node, "_parameter_overrides", None)
    if not isinstance(overrides, dict):
        return
    fixed = {}
    for name in lockstep_topics():
        fixed[node.resolve_topic_name(name)] = name
        fixed["/" + name.lstrip("/")] = name
    for key in sorted(overrides):
        topic = override_topic(key)
        if topic is None or topic not in fixed:
            continue
        raise P.ConfigError(
            f"node {node.get_fully_qualified_name()}: parameter {key!r} refused: {topic} is a "
            f"lockstep tick topic ({fixed[topic]!r}); its QoS stays reliable with KEEP_ALL "
            "history, because the graph pairs its messages by order and a dropped or "
            "overwritten sample would pair the wrong ticks. QoS overrides apply to the event "
            "topics (diagnostics, faults)")


def reliable_subscription_count(node: Node, publisher: Publisher, topic: str) -> int:
    """Reliable readers of ``node``'s ``publisher`` on ``topic`` (resolved name), the ones
    that take every sample. rclpy's time source of a node under ``use_sim_time`` reads
    ``/clock`` best effort; it must not stand in for the recorder's reliable reader. Counted
    both ways (matched on the writer side less the best-effort readers the graph shows, and
    the reliable readers the graph shows), the smaller of the two."""
    infos = node.get_subscriptions_info_by_topic(topic)
    reliable = sum(1 for i in infos if i.qos_profile.reliability == ReliabilityPolicy.RELIABLE)
    return min(reliable, publisher.get_subscription_count() - (len(infos) - reliable))
