# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The publish tap (nodes.tap): a live view in this process takes the bytes as published."""

import pytest
from std_msgs.msg import Float64

from halfev_ros.io.cdr.message import float64_bytes
from halfev_ros.nodes import tap
from halfev_ros.nodes.backpressure import held_publish

pytestmark = pytest.mark.graph


class _Keep:
    def __init__(self, wanted):
        self.wanted, self.got = wanted, []

    def sink(self, topic):
        if topic not in self.wanted:
            return None
        return lambda data: self.got.append((topic, bytes(data)))


def _node(context):
    import rclpy
    node = rclpy.create_node("tap_test", namespace="/tap", context=context)
    node.values = {"output_timeout": 1.0}
    return node


def test_a_tapped_publish_hands_each_message_on_after_publishing_it(rclpy_context):
    node = _node(rclpy_context)
    keep = _Keep({"/tap/vehicle_speed"})
    tap.install(keep)
    try:
        wanted = node.create_publisher(Float64, "vehicle_speed", 10)
        other = node.create_publisher(Float64, "wheel_speed", 10)
        publish, plain = held_publish(node, wanted, "vehicle_speed"), \
            held_publish(node, other, "wheel_speed")
        for v in (1.0, 2.5):
            publish(float64_bytes(v))
            plain(float64_bytes(v))
    finally:
        tap.remove(keep)
    assert keep.got == [("/tap/vehicle_speed", float64_bytes(1.0)),
                        ("/tap/vehicle_speed", float64_bytes(2.5))]
    # made after the tap went: the plain publish function, nothing handed on
    later = held_publish(node, wanted, "vehicle_speed")
    later(float64_bytes(3.0))
    assert len(keep.got) == 2
    node.destroy_node()


def test_several_taps_each_get_what_they_want_and_count_as_readers_if_they_record(
        rclpy_context):
    node = _node(rclpy_context)
    view, recorder = _Keep({"/tap/vehicle_speed"}), _Keep({"/tap/vehicle_speed", "/tap/hall"})
    recorder.records = lambda topic: topic in recorder.wanted
    view.records = lambda topic: False   # a live view is no reader the lockstep waits for
    tap.install(view)
    tap.install(recorder)
    tap.install(view)   # the same one again: once
    try:
        assert tap.readers("/tap/vehicle_speed") == 1 and tap.readers("/tap/hall") == 1
        assert tap.readers("/tap/wheel_speed") == 0
        pub = node.create_publisher(Float64, "vehicle_speed", 10)
        held_publish(node, pub, "vehicle_speed")(float64_bytes(4.0))
    finally:
        tap.remove(view)
        tap.remove(recorder)
    sent = [("/tap/vehicle_speed", float64_bytes(4.0))]
    assert view.got == sent and recorder.got == sent
    assert tap.sink_for("/tap/vehicle_speed") is None and tap.readers("/tap/hall") == 0
    node.destroy_node()
