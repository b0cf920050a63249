# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""A user's speed controller that breaks the speed_pi role's contract in one way (no halfev_ros
import): ``python misbehaving_controller.py twice|never|late|float32|best_effort``.

twice: two current_ref in tick 5; never: a publisher that never publishes; late: tick 20's
answer 12 s late (input_timeout is 10 s); float32: current_ref as std_msgs/Float32;
best_effort: a best-effort publisher. Otherwise like speed_controller.py (P control on
vehicle_speed and speed_ref).
"""

import sys
import time
from collections import deque

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float32, Float64

QOS = QoSProfile(depth=1000, history=HistoryPolicy.KEEP_ALL,
                 reliability=ReliabilityPolicy.RELIABLE)
BEST_EFFORT = QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST,
                         reliability=ReliabilityPolicy.BEST_EFFORT)


class Misbehaving(Node):
    def __init__(self, how):
        super().__init__("bad_speed_controller")
        self.how, self.tick = how, 0
        self.speeds, self.refs = deque(), deque()
        kind = Float32 if how == "float32" else Float64
        self.msg = kind
        self.pub = self.create_publisher(kind, "current_ref",
                                         BEST_EFFORT if how == "best_effort" else QOS)
        self.create_subscription(Float64, "vehicle_speed", self.on_speed, QOS)
        self.create_subscription(Float64, "speed_ref", self.on_ref, QOS)

    def on_speed(self, msg):
        self.speeds.append(msg.data)
        self.answer()

    def on_ref(self, msg):
        self.refs.append(msg.data)
        self.answer()

    def answer(self):
        while self.speeds and self.refs:
            out = self.msg(data=200.0 * (self.refs.popleft() - self.speeds.popleft()))
            if self.how == "never":
                continue
            if self.how == "late" and self.tick == 20:
                time.sleep(12.0)
            self.pub.publish(out)
            if self.how == "twice" and self.tick == 5:
                self.pub.publish(out)
            self.tick += 1


def main():
    rclpy.init(args=sys.argv)
    node = Misbehaving(sys.argv[1])
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
