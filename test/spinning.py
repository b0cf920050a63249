# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Spinning helpers shared by the tests that drive nodes in their own rclpy context."""

import time


def spin(ex, seconds, until=None, step=0.05):
    """Spin the executor ``ex`` for up to ``seconds`` [s] in ``step`` slices (always with a
    timeout: the EventsExecutor hangs without one); with ``until``, stop as soon as it
    returns True and say whether it did; without, return True."""
    from rclpy.task import Future
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        ex.spin_until_future_complete(Future(), timeout_sec=step)
        if until is not None and until():
            return True
    return until is None


def probe(context, ns):
    """A plain node ``probe`` in namespace ``ns`` of ``context`` and an EventsExecutor
    spinning it: the test's own view of the graph."""
    import rclpy
    from rclpy.experimental import EventsExecutor
    node = rclpy.create_node("probe", namespace=ns, context=context)
    ex = EventsExecutor(context=context)
    ex.add_node(node)
    return node, ex
