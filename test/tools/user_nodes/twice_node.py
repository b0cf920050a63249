# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""A user's node in any role that answers tick 5 twice (no halfev_ros import), written from
the role table of docs/roles.md: ``python twice_node.py ROLE [--ros-args ...]``.

It subscribes the role's needed inputs (reliable, KEEP_ALL), pairs the n-th message of each
tick input, and answers each tick once with a simple law (driver: a constant reference;
speed_pi: P control on the vehicle speed; traction: current_ref passed on; current_pi: duty
0; commutation: every switch off), except tick 5, answered twice. ``make_node(role,
namespace)`` gives the node for an executor of the caller's.
"""

import sys
from collections import deque

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray, UInt8MultiArray

QOS = QoSProfile(depth=1000, history=HistoryPolicy.KEEP_ALL,
                 reliability=ReliabilityPolicy.RELIABLE)
TWICE_AT = 5

# role: (tick inputs paired one per tick, other inputs, output topic, output type)
ROLES = {
    "driver": ((("wheel_state", JointState),), (), "speed_ref", Float64),
    "speed_pi": ((("vehicle_speed", Float64), ("speed_ref", Float64)), (), "current_ref",
                 Float64),
    "traction": ((("wheel_speed", Float64), ("vehicle_speed", Float64),
                  ("current_ref", Float64)), (), "traction_ref", Float64),
    # the reference joins once per speed tick: subscribed, not paired per current tick
    "current_pi": ((("hall", UInt8MultiArray), ("phase_currents", Float64MultiArray)),
                   (("current_ref", Float64),), "duty", Float64),
    "commutation": ((("hall", UInt8MultiArray), ("duty", Float64)), (), "gates",
                    Float64MultiArray),
}


def answer(role, got):
    if role == "driver":
        return Float64(data=16.0)
    if role == "speed_pi":
        return Float64(data=200.0 * (got["speed_ref"].data - got["vehicle_speed"].data))
    if role == "traction":
        return Float64(data=got["current_ref"].data)
    if role == "current_pi":
        return Float64(data=0.0)
    return Float64MultiArray(data=[0.0] * 6)


class TwiceNode(Node):
    def __init__(self, role, namespace=None):
        kwargs = {} if namespace is None else {"namespace": namespace}
        super().__init__(f"twice_{role}", **kwargs)
        paired, other, output, kind = ROLES[role]
        self.role, self.tick = role, 0
        self.queues = {name: deque() for name, _ in paired}
        self.pub = self.create_publisher(kind, output, QOS)
        for name, msg in paired:
            self.create_subscription(msg, name, self.on(name), QOS)
        for name, msg in other:
            self.create_subscription(msg, name, lambda _msg: None, QOS)

    def on(self, name):
        def callback(msg):
            self.queues[name].append(msg)
            while all(self.queues.values()):
                got = {k: q.popleft() for k, q in self.queues.items()}
                out = answer(self.role, got)
                self.pub.publish(out)
                if self.tick == TWICE_AT:
                    self.pub.publish(out)
                self.tick += 1
        return callback


def make_node(role, namespace=None):
    return TwiceNode(role, namespace)


def main():
    rclpy.init(args=sys.argv)
    node = TwiceNode(sys.argv[1])
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
