# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""A speed controller node written from the halfev_ros topic contract alone.

In: ``vehicle_speed`` and ``speed_ref`` (std_msgs/Float64, m/s). Out:
``current_ref`` (std_msgs/Float64, A). Every topic reliable with KEEP_ALL
history; in lockstep the plant waits for one answer per speed-loop tick, so the
node pairs the n-th message of each input and answers it once. Run alone:
``ros2 run my_speed_controller speed_controller`` (or ``python -m
my_speed_controller.speed_controller``) beside ``halfev-launch --external speed_pi``.
"""

from collections import deque

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64

from my_speed_controller.law import SpeedPI

# Lockstep pairs messages by their order: reliable, keep every sample.
TICK_QOS = QoSProfile(depth=1000, history=HistoryPolicy.KEEP_ALL,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)
INPUTS = ("vehicle_speed", "speed_ref")


class SpeedController(Node):
    """The PI of :class:`my_speed_controller.law.SpeedPI` on the vehicle speed."""

    def __init__(self, **kwargs):
        super().__init__("my_speed_controller", **kwargs)
        params = {
            "kp": self.declare_parameter("kp", 60.0).value,                  # A s/rad
            "ki": self.declare_parameter("ki", 400.0).value,                 # A/rad
            "current_limit": self.declare_parameter("current_limit", 120.0).value,   # A
            "wheel_radius": self.declare_parameter("wheel_radius", 0.28).value,      # m
            "initial_integral": self.declare_parameter("initial_integral", 0.0).value,  # A
        }
        rate = self.declare_parameter("speed_loop_rate", 1000.0).value       # Hz
        params["dt"] = 1.0 / rate
        self.law = SpeedPI()
        self.law.reset(params)
        self.queues = {name: deque() for name in INPUTS}
        self.answers = 0
        self.pub = self.create_publisher(Float64, "current_ref", TICK_QOS)
        for name in INPUTS:
            self.create_subscription(Float64, name, self._receiver(name), TICK_QOS)

    def _receiver(self, name):
        def receive(msg):
            self.queues[name].append(msg.data)
            while all(self.queues.values()):   # tick n: the n-th message of every input
                inputs = {k: q.popleft() for k, q in self.queues.items()}
                self.pub.publish(Float64(data=self.law.step(inputs)))
                self.answers += 1
        return receive


def main(args=None):
    rclpy.init(args=args)
    node = SpeedController()
    try:
        while rclpy.ok():
            rclpy.spin_once(node, timeout_sec=0.5)
    except (KeyboardInterrupt, ExternalShutdownException):   # Ctrl-C, SIGTERM: a clean stop
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
