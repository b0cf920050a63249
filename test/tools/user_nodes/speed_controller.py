# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""A user's speed controller written from docs/roles.md alone (imports nothing of halfev_ros).

Reads vehicle_speed and speed_ref (m/s), answers each speed-loop tick with one current_ref
(A) on reliable KEEP_ALL topics: a PI on the speed error, wheel radius 0.28 m, 1 kHz.
``python speed_controller.py [--ros-args ...]``; exits at SIGINT.
"""

import sys
from collections import deque

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64

KP, KI, LIMIT, RADIUS, DT = 60.0, 400.0, 120.0, 0.28, 1e-3
QOS = QoSProfile(depth=1000, history=HistoryPolicy.KEEP_ALL,
                 reliability=ReliabilityPolicy.RELIABLE)


class SpeedController(Node):
    def __init__(self):
        super().__init__("my_speed_controller")
        self.speeds, self.refs, self.integral = deque(), deque(), 0.0
        self.pub = self.create_publisher(Float64, "current_ref", QOS)
        self.create_subscription(Float64, "vehicle_speed", self.on_speed, QOS)
        self.create_subscription(Float64, "speed_ref", self.on_ref, QOS)

    def on_speed(self, msg):
        self.speeds.append(msg.data)
        self.answer()

    def on_ref(self, msg):
        self.refs.append(msg.data)
        self.answer()

    def answer(self):   # the n-th vehicle_speed with the n-th speed_ref: one reply per tick
        while self.speeds and self.refs:
            error = (self.refs.popleft() - self.speeds.popleft()) / RADIUS
            self.integral = min(max(self.integral + KI * DT * error, -LIMIT), LIMIT)
            self.pub.publish(Float64(data=min(max(KP * error + self.integral, -LIMIT), LIMIT)))


def main():
    rclpy.init(args=sys.argv)
    node = SpeedController()
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
