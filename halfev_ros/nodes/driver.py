# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Driver node: plays the scenario's speed reference on ``speed_ref``.

One reference per speed-loop tick, answering each ``wheel_state`` message
(published by the plant at every speed-loop tick of its namespace, stamped
with the sim time) with ``speed_ref(t)`` [m/s] of the scenario (hold, ramp or
drive cycle). Using the plant's own stamped message, rather than the global
``/clock``, keeps vehicles in different namespaces apart.
"""

from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from halfev_ros.config.params import Spec
from halfev_ros.config.scenario import Scenario
from halfev_ros.io.cdr.message import float64_bytes
from halfev_ros.nodes.common import HalfevNode, TICK_QOS, main_for, raw_publish
from halfev_ros.nodes.decode import header_stamp_ns
from halfev_ros.nodes.guard import InputGuard
from halfev_ros.nodes.ready import ReadyAnnouncer, ready_spec

DRIVER_PARAMS = {
    "scenario": Spec(str, "paper_2022", "", "Scenario name in config/scenarios or a YAML path",
                     read_only=True),
    "reference_bag": Spec(str, "", "", "Replay the speed_ref recorded in this bag (the n-th "
                          "recorded value answers the n-th wheel_state) instead of the "
                          "scenario's", read_only=True),
    "reference_topic": Spec(str, "", "", "Topic of the recorded reference in reference_bag "
                            "(default: speed_ref under this node's namespace, or the only "
                            "speed_ref in the bag)", read_only=True),
    "extra_subscribers": ready_spec(),
}


class DriverNode(HalfevNode):
    node_name = "driver"
    schema_name = "driver"

    def __init__(self, **kwargs):
        super().__init__("driver", DRIVER_PARAMS, **kwargs)
        replay = bool(self.values["reference_bag"])
        self.scenario = None if replay else Scenario.load(self.values["scenario"])
        self.recorded = self._load_reference() if replay else None
        self.tick = 0
        self.guard = InputGuard(self)
        self.pub = self.create_publisher(Float64, "speed_ref", TICK_QOS)
        self.ready = ReadyAnnouncer(self, {"speed_ref": self.pub},
                                    self.values["extra_subscribers"])
        self._publish = raw_publish(self.pub)
        self.create_subscription(JointState, "wheel_state", self.on_wheel_state, TICK_QOS,
                                 raw=True)

    def _load_reference(self):
        from halfev_ros.io import bag
        from halfev_ros.config.params import ConfigError
        path = self.values["reference_bag"]
        try:
            types = bag.topic_types(path)
        except Exception as exc:  # noqa: BLE001 - missing or unreadable bag
            raise ConfigError(f"reference_bag {path!r}: not a readable bag ({exc})") from None
        topic = self.values["reference_topic"]
        if not topic:
            own = f"{self.get_namespace().rstrip('/')}/speed_ref"
            found = [t for t in types if t.rsplit("/", 1)[-1] == "speed_ref"]
            topic = own if own in types else (found[0] if len(found) == 1 else "")
        if topic not in types:
            raise ConfigError(f"reference_bag {path!r}: no speed_ref topic "
                              f"{'(' + topic + ') ' if topic else ''}to replay; topics: "
                              f"{sorted(types)}")
        values = bag.read_arrays(path, topic).data
        self.get_logger().info(f"replaying {len(values)} recorded references from {path} "
                               f"({topic})")
        return values

    def on_wheel_state(self, data):
        if self.recorded is not None:
            if self.tick >= len(self.recorded):
                self.fail(f"reference_bag: the recording ends after {len(self.recorded)} "
                          "references")
                return
            value = float(self.recorded[self.tick])
        else:
            value = self.scenario.speed_ref(header_stamp_ns(data, JointState) / 1e9)
        self.tick += 1
        self._publish(float64_bytes(value))


def main(args=None):
    return main_for(DriverNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
