# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""``exit_on_run_end``: a node of a hand-started graph ends when its vehicle's plant has ended.

The plant process exits when its run completes (or fails); every other node
would otherwise keep waiting for ticks that never come. With the parameter
``exit_on_run_end: true`` a node looks at the ROS graph every
:data:`WATCH_PERIOD` (steady clock: under ``use_sim_time`` the node clock stops
with the plant) and ends its own run once the plant of its namespace, seen
before, has been gone for :data:`GONE_CHECKS` looks in a row (the last
messages reach the node first: the plant flushes its publishers before it
leaves). A plant not yet started is waited for. Nothing of the tick path runs
here.
"""

from collections.abc import Callable

from rclpy.clock import Clock, ClockType
from rclpy.node import Node

# How often the graph is looked at [s].
WATCH_PERIOD = 0.5
# Looks in a row without the plant before the run counts as ended.
GONE_CHECKS = 2
DESCRIPTION = ("End this node when the plant of its namespace has ended its run (left the "
               "ROS graph after being seen): for graphs started node by node")


def plant_fqn(namespace: str) -> str:
    """``/car1/plant`` of the namespace ``/car1`` (``/plant`` in the root namespace)."""
    return namespace.rstrip("/") + "/plant"


class RunEndWatch:
    """Calls ``on_end()`` once when the plant of ``node``'s namespace has left the graph."""

    def __init__(self, node: Node, on_end: Callable[[], None]) -> None:
        self.node = node
        self.on_end = on_end
        self.plant = plant_fqn(node.get_namespace())
        self.seen = False
        self.gone = 0
        self.ended = False
        self.timer = node.create_timer(WATCH_PERIOD, self.look,
                                       clock=Clock(clock_type=ClockType.STEADY_TIME))

    def plant_present(self) -> bool:
        """Is the plant of the namespace in the ROS graph now?"""
        ns, name = self.plant.rsplit("/", 1)
        ns = ns or "/"
        return any(n == name and s == ns
                   for n, s in self.node.get_node_names_and_namespaces())

    def look(self) -> None:
        """One look at the graph (a steady timer's callback)."""
        if self.ended:
            return
        if self.plant_present():
            self.seen, self.gone = True, 0
            return
        if not self.seen:
            return   # the plant has not started yet
        self.gone += 1
        if self.gone >= GONE_CHECKS:
            self.ended = True
            self.node.get_logger().info(f"the plant {self.plant} has ended its run: exiting "
                                        "(exit_on_run_end)")
            self.on_end()
