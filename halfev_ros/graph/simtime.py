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

It uses two attributes of rclpy 9's ``Node``/``TimeSource`` (``_time_source``,
``_clock_sub``); under another rclpy layout it changes nothing.
"""

from halfev_ros.io.cdr.message import clock_time_ns


def _time_source(node):
    ts = getattr(node, "_time_source", None)
    if ts is None or not hasattr(ts, "_clock_sub") or not hasattr(ts, "_last_time_set"):
        return None
    return ts


def share_clock_subscription(nodes):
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
    clocks = [n.get_clock() for n, _ in active]

    def on_clock(data):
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
    sub = host.create_subscription(Clock, "/clock", on_clock,
                                   QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT),
                                   raw=True)
    base = getattr(host, "_base_entities", None)
    if base is not None:
        base[1].append(sub)   # a managed node's cleanup keeps what its constructor made
    return len(active)


def _host(nodes):
    """The node to carry the reader: one without a lifecycle (the recorder) if there is
    one, since a managed node's cleanup destroys what it created after its start."""
    plain = [n for n in nodes if not hasattr(n, "trigger_configure")]
    return (plain or nodes)[0]
