# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Traction control node: speed_pi's ``current_ref`` limited by the slip -> ``traction_ref``.

Between speed_pi and current_pi when ``traction.enabled`` (current_pi then takes
``traction_ref``; without it the graph is the plain cascade). The slip comes
from ``wheel_speed`` and ``vehicle_speed`` (the free rear wheel's speed), both at
the speed loop; the law is ``model.control.traction``. Lockstep pairs the n-th
``wheel_speed``, ``vehicle_speed`` and ``current_ref``; paced mode answers every
``current_ref`` with the latest speeds. Inactive (lifecycle), every tick is answered with
0 A; activated again the slip PI starts unrestricted as at the first activation.
"""

import struct

from std_msgs.msg import Float64, Float64MultiArray

from halfev_ros.config.params import loop_ratio, tick_period_ns
from halfev_ros.io.cdr.layout import MultiArrayLayout
from halfev_ros.io.cdr.message import float64_bytes, float64_from_bytes
from halfev_ros.model.control.pi import P_MAX
from halfev_ros.model.control.traction import TractionControl
from halfev_ros.nodes.backpressure import held_publish
from halfev_ros.nodes.common import TICK_QOS, HalfevNode, main_for
from halfev_ros.nodes.decode import _deserialized, float64_data
from halfev_ros.nodes.guard import InputGuard
from halfev_ros.nodes.lockstep import Lockstep
from halfev_ros.nodes.pinning import ProducerPins
from halfev_ros.nodes.ready import OutputsMatched, controller_schema, declare_external_roles


class _InputsReady(OutputsMatched):
    """Ready once the output is matched and every input sees its producer: the plant's
    own start check counts only speed_pi among the readers of the speeds."""

    def __init__(self, node, publishers, extra, subscriptions):
        super().__init__(node, publishers, extra, settings={"traction": True})
        self.subscriptions = subscriptions

    def missing(self):
        out = super().missing()
        for topic, sub in self.subscriptions.items():
            if sub.get_publisher_count() < 1:
                out[topic] = (sub.get_publisher_count(), 1)
        return out


# plant_state labels of the estimated target's measurements (the first labels of every layout)
MEASURED = ("slip", "tire_force", "normal_load_front")


class PlantStateReader:
    """The :data:`MEASURED` values of a serialized ``plant_state``: the labelled layout of the
    first message is kept, and a message with the same layout bytes is read in place."""

    def __init__(self):
        self.prefix = None
        self.index = None
        self.count = 0

    def __call__(self, data):
        """The (slip, tire force [N], front load [N]) of ``data``, or None if malformed or
        without those labels."""
        data = bytes(data)
        p = self.prefix
        if p is not None and len(data) == len(p) + 8 * self.count and data.startswith(p):
            values = struct.unpack_from(f"<{self.count}d", data, len(p))
            return tuple(values[i] for i in self.index)
        msg = _deserialized(data, Float64MultiArray)
        if msg is None:
            return None
        labels = [d.label for d in msg.layout.dim]
        if any(name not in labels for name in MEASURED) or len(msg.data) != len(labels):
            return None
        self.index = tuple(labels.index(name) for name in MEASURED)
        self.count = len(labels)
        self.prefix = MultiArrayLayout.labelled(labels).prefix(self.count, 8)
        return tuple(float(msg.data[i]) for i in self.index)


class TractionNode(HalfevNode):
    node_name = "traction"
    schema_name = "traction"
    safe_output = "traction_ref 0 A"

    def __init__(self, **kwargs):
        super().__init__("traction", controller_schema(),
                         **kwargs)
        self.external_roles = declare_external_roles(self)   # readers at activation

    def configure(self):
        v = self.values
        self.control = TractionControl(v, loop_ratio(v) * tick_period_ns(v) / 1e9,
                                       v["wheel_radius"])
        self.control.update(0.0, 0.0, 0.0)   # compile (or load) before the first tick
        self.control = TractionControl(v, loop_ratio(v) * tick_period_ns(v) / 1e9,
                                       v["wheel_radius"])
        self.lockstep = v["mode"] == "lockstep"
        # tick n: the n-th wheel_speed, current_ref and plant_state, and the n-th vehicle_speed
        # (held, ratio 1)
        self.ticks = Lockstep(self._tick, ("wheel_speed", "current_ref", "plant_state"),
                              held=("vehicle_speed", 1, self._take_vehicle_speed))
        self.put_wheel_speed = self.ticks.input("wheel_speed")
        self.put_vehicle_speed = self.ticks.input("vehicle_speed")
        self.put_current_ref = self.ticks.input("current_ref")
        self.put_plant_state = self.ticks.input("plant_state")
        self.read_state = PlantStateReader()
        self.guard = InputGuard(self)
        self.w = self.v = 0.0
        self.measured = (0.0, 0.0, 0.0)
        self.pub = self.create_publisher(Float64, "traction_ref", TICK_QOS)
        self._publish = held_publish(self, self.pub, "traction_ref")
        self.pins = ProducerPins(self, self.lockstep)
        subs = {"wheel_speed": self.pins.subscribe(Float64, "wheel_speed", self.on_wheel_speed),
                "vehicle_speed": self.pins.subscribe(Float64, "vehicle_speed",
                                                     self.on_vehicle_speed),
                "current_ref": self.pins.subscribe(Float64, "current_ref", self.on_current_ref),
                "plant_state": self.pins.subscribe(Float64MultiArray, "plant_state",
                                                   self.on_plant_state)}
        # the recorder takes traction_ref once it sees this publisher (an optional topic)
        self.ready = _InputsReady(self, {"traction_ref": self.pub}, v["extra_subscribers"], subs)
        if self.lockstep:
            self.guard.watch(self.ticks, self._missing, v["input_timeout"])

    def answers_allowed(self, topic):
        """Conformance of a user's node upstream: ``current_ref`` messages allowed so far, one
        per speed tick begun (at most one beyond those answered here)."""
        return self.ticks.tick + 1 if topic == "current_ref" else None

    def answer_floor(self, topic):
        """The input of a user's speed_pi's tick that this node reads too: no current_ref of
        tick n is older than the n-th ``wheel_speed`` (the plant publishes it before the
        other speed-loop topics; :meth:`halfev_ros.nodes.pinning.ProducerPins._conformance`)."""
        return "wheel_speed" if topic == "current_ref" else None

    @property
    def tick(self):
        """Lockstep ticks answered so far."""
        return self.ticks.tick

    def activate(self):
        self.ready.wait(self.values["activate_timeout"])
        if self.activations:   # the slip PI unrestricted again, as at the first activation
            self.control.pi.reset(self.control.pi.p[P_MAX])

    def on_values_changed(self, v):
        self.pins.update_validity()
        self.control.configure(v)
        self.control.pi.p[P_MAX] = v["current_limit"]

    def _missing(self):
        if not self.ticks.ready("wheel_speed"):
            return "wheel_speed", "plant"
        if not self.ticks.ready("vehicle_speed"):
            return "vehicle_speed", "plant"
        if not self.ticks.ready("plant_state"):
            return "plant_state", "plant"
        return "current_ref", "speed_pi"

    def _scalar(self, data, topic):
        x = float64_from_bytes(data)
        return self.guard.scalar(float64_data(data) if x is None else x, topic, 0.0)

    def on_wheel_speed(self, data):
        w = self._scalar(data, "wheel_speed")
        if self.lockstep:
            self.put_wheel_speed(w)
        else:
            self.w = w

    def on_vehicle_speed(self, data):
        v = self._scalar(data, "vehicle_speed")
        if self.lockstep:
            self.put_vehicle_speed(v)
        else:
            self.v = v

    def on_plant_state(self, data):
        values = self.read_state(data)
        if values is None or not all(x * 0.0 == 0.0 for x in values):
            self.guard.reject("plant_state", "expected the labelled, finite values "
                              f"{list(MEASURED)}: no slip estimate this tick")
            values = (0.0, 0.0, 0.0)   # no point to fit: the estimate says dry
        if self.lockstep:
            self.put_plant_state(values)
        else:
            self.measured = values

    def on_current_ref(self, data):
        demand = self._scalar(data, "current_ref")
        if self.lockstep:
            self.put_current_ref(demand)
        else:
            self.step(demand, self.w, self.v)

    def _take_vehicle_speed(self, v):
        self.v = v

    def _tick(self, w, demand, measured):
        self.measured = measured
        self.step(demand, w, self.v)

    def step(self, demand, w, v):
        """One speed-loop tick: demand [A], wheel speed w [rad/s], vehicle speed v [m/s];
        the latest plant_state measurements."""
        if self.active:
            i_ref = self.control.update(demand, w, v, *self.measured)
        else:
            i_ref = 0.0
            self.inactive_ticks += 1
        self._publish(float64_bytes(i_ref))


def main(args=None):
    return main_for(TractionNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
