# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Driver node: plays the scenario's speed reference on ``speed_ref``.

One reference per speed-loop tick, answering each ``wheel_state`` message
(published by the plant at every speed-loop tick of its namespace, stamped
with the sim time) with ``speed_ref(t)`` [m/s] of the scenario (hold, ramp or
drive cycle). Using the plant's own stamped message, rather than the global
``/clock``, keeps vehicles in different namespaces apart.

Inactive (lifecycle), every ``wheel_state`` is answered with 0 m/s: the speed PI then
brakes to a stop within its current limit (and traction control, when on), where holding
the last reference would keep driving with nobody giving it. A recorded reference
(``reference_bag``) keeps its count meanwhile, so it stays aligned with the ticks.
"""

from collections.abc import Mapping, Sequence
from typing import Any

from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from halfev_ros.config.params import Spec
from halfev_ros.config.scenario import Scenario
from halfev_ros.io.cdr.message import float64_bytes
from halfev_ros.nodes.backpressure import held_publish
from halfev_ros.nodes.base import HalfevNode
from halfev_ros.nodes.decode import header_stamp_ns
from halfev_ros.nodes.guard import InputGuard
from halfev_ros.nodes.parameters import mode_spec
from halfev_ros.nodes.pinning import ProducerPins, tick_io_schema
from halfev_ros.nodes.process import main_for
from halfev_ros.nodes.qos import TICK_QOS
from halfev_ros.nodes.ready import OutputsMatched, declare_external_roles, lifecycle_schema

DRIVER_PARAMS = {
    "scenario": Spec(str, "paper_2022", "", "Scenario name in config/scenarios or a YAML path",
                     read_only=True),
    "reference_bag": Spec(str, "", "", "Replay the speed_ref recorded in this bag (the n-th "
                          "recorded value answers the n-th wheel_state) instead of the "
                          "scenario's", read_only=True),
    "reference_topic": Spec(str, "", "", "Topic of the recorded reference in reference_bag "
                            "(default: speed_ref under this node's namespace, or the only "
                            "speed_ref in the bag)", read_only=True),
    **lifecycle_schema(),
    "mode": mode_spec(),
    **tick_io_schema(),
}


class DriverNode(HalfevNode):
    node_name = "driver"
    schema_name = "driver"
    safe_output = "speed_ref 0 m/s"

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("driver", DRIVER_PARAMS, **kwargs)
        self.external_roles = declare_external_roles(self)   # readers at activation

    def configure(self) -> None:
        replay = bool(self.values["reference_bag"])
        self.scenario = None if replay else Scenario.load(self.values["scenario"])
        self.recorded = self._load_reference() if replay else None
        self.tick = 0
        self.value = 0.0   # the latest reference: the answer to a malformed wheel_state
        self.guard = InputGuard(self)
        self.pub = self.create_publisher(Float64, "speed_ref", TICK_QOS)
        self.ready = OutputsMatched(self, {"speed_ref": self.pub},
                                    self.values["extra_subscribers"])
        self._publish = held_publish(self, self.pub, "speed_ref")
        self.pins = ProducerPins(self, self.values["mode"] == "lockstep", self.guard)
        self.pins.subscribe(JointState, "wheel_state", self.on_wheel_state)

    def activate(self) -> None:
        self.ready.wait(self.values["activate_timeout"])

    def on_values_changed(self, values: Mapping[str, Any]) -> None:
        self.pins.update_validity()

    def _load_reference(self):
        from halfev_ros.config.params import ConfigError
        from halfev_ros.io import bag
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

    def on_wheel_state(self, data: bytes) -> None:
        """One speed tick: the reference answering this ``wheel_state`` message."""
        if self.recorded is not None:
            if self.tick >= len(self.recorded):
                self.fail(f"reference_bag: the recording ends after {len(self.recorded)} "
                          "references")
                return
            value = float(self.recorded[self.tick])
        else:
            t_ns = header_stamp_ns(data, JointState)
            if t_ns is None:   # one answer per tick all the same: the latest reference again
                self.guard.reject("wheel_state", "malformed message: the latest reference "
                                  "repeated")
                value = self.value
            else:
                assert self.scenario is not None   # not a replay: the scenario's reference
                value = self.scenario.speed_ref(t_ns / 1e9)
        self.value = value
        self.tick += 1
        if not self.active:
            value = 0.0
            self.inactive_ticks += 1
        self._publish(float64_bytes(value))


def main(args: Sequence[str] | None = None) -> int:
    return main_for(DriverNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
