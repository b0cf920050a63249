# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""A node around a Python law (:mod:`halfev_ros.sim.controller`): the same class offline
and in the graph.

A plain rclpy node (not managed), as a user's own node would be: it subscribes
to the role's tick inputs (reliable, KEEP_ALL), pairs the n-th message of each
input into tick n, calls the law's ``step`` with them and publishes its answer
on the role's output, one per tick. The offline runner calls the law with the
same values in the same order, so graph and offline give the same trajectory.
"""

from collections import deque

from rclpy.node import Node
from std_msgs.msg import Float64

from halfev_ros.nodes.common import TICK_QOS
from halfev_ros.sim.controller import LAW_ROLES, law_output, new_law


class LawNode(Node):
    """The role ``role`` played by an instance of the law class ``cls``, reset with
    ``params`` (:func:`halfev_ros.sim.controller.law_params`)."""

    def __init__(self, cls, params, role="speed_pi", **kwargs):
        super().__init__(role, **kwargs)
        spec = LAW_ROLES[role]
        self.role = role
        self.law = new_law(cls, params)
        self.inputs = spec["inputs"]
        self.queues = {name: deque() for name in self.inputs}
        self.ticks = 0
        self.pub = self.create_publisher(Float64, spec["output"], TICK_QOS)
        self.subs = [self.create_subscription(Float64, name, self._receiver(name), TICK_QOS)
                     for name in self.inputs]

    def _receiver(self, name):
        queue = self.queues[name]

        def receive(msg):
            queue.append(msg.data)
            self._answer()
        return receive

    def _answer(self):
        """Answer every tick whose inputs have all arrived (lockstep: one answer per tick)."""
        while all(self.queues.values()):
            values = {name: self.queues[name].popleft() for name in self.inputs}
            self.pub.publish(Float64(data=law_output(self.law, values, self.role)))
            self.ticks += 1
