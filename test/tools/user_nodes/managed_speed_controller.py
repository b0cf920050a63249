# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""A user's managed speed controller (rclpy.lifecycle, no halfev_ros import), started
unconfigured: ``python managed_speed_controller.py [--ros-args ...]``.

on_configure subscribes vehicle_speed and speed_ref and creates the current_ref publisher
(reliable, KEEP_ALL); while active it answers each speed tick once (P control, 30 A per m/s).
"""

import sys
from collections import deque

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64

QOS = QoSProfile(depth=1000, history=HistoryPolicy.KEEP_ALL,
                 reliability=ReliabilityPolicy.RELIABLE)


class ManagedSpeedController(LifecycleNode):
    def __init__(self):
        super().__init__("managed_speed_controller")

    def on_configure(self, state):
        self.queues = {"vehicle_speed": deque(), "speed_ref": deque()}
        self.pub = self.create_lifecycle_publisher(Float64, "current_ref", QOS)
        for name in self.queues:
            self.create_subscription(Float64, name, self.on(name), QOS)
        self.get_logger().info("configured")
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state):
        self.get_logger().info("activated")
        return super().on_activate(state)

    def on(self, name):
        def callback(msg):
            self.queues[name].append(msg.data)
            while all(self.queues.values()):
                v_ref = self.queues["speed_ref"].popleft()
                v = self.queues["vehicle_speed"].popleft()
                self.pub.publish(Float64(data=30.0 * (v_ref - v)))
        return callback


def main():
    rclpy.init(args=sys.argv)
    node = ManagedSpeedController()
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
