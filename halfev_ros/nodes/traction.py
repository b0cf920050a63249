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

import copy
import functools
import struct
from collections.abc import Mapping, Sequence
from typing import Any

from rclpy.publisher import Publisher
from rclpy.subscription import Subscription
from std_msgs.msg import Float64, Float64MultiArray

from halfev_ros.io.cdr.layout import MultiArrayLayout
from halfev_ros.io.cdr.message import float64_bytes
from halfev_ros.model.control.pi import P_MAX
from halfev_ros.model.control.traction import TractionControl
from halfev_ros.nodes.decode import _deserialized
from halfev_ros.nodes.process import main_for
from halfev_ros.nodes.ready import OutputsMatched
from halfev_ros.nodes.tick import Input, TickNode, scalar_decoder, speed_loop_period


class _InputsReady(OutputsMatched):
    """Ready once the output is matched and every input sees its producer: the plant's
    own start check counts only speed_pi among the readers of the speeds."""

    def __init__(self, node: TickNode, publishers: Mapping[str, Publisher], extra: int,
                 subscriptions: Mapping[str, Subscription]) -> None:
        super().__init__(node, publishers, extra, settings={"traction": True})
        self.subscriptions = subscriptions

    def missing(self) -> dict[str, tuple[int, int]]:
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

    def __init__(self) -> None:
        self.prefix: bytes | None = None
        self.index: tuple[int, ...] = ()
        self.count = 0

    def __call__(self, data: bytes) -> tuple[float, ...] | None:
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


class TractionNode(TickNode):
    """The slip limiter of speed_pi's current reference (``TractionControl``)."""

    node_name = "traction"
    output = ("traction_ref", Float64)
    safe_output = "traction_ref 0 A"

    def configure_law(self, v: Mapping[str, Any]) -> None:
        self.control = TractionControl(v, speed_loop_period(v), v["wheel_radius"])
        self.read_state = PlantStateReader()
        self.v = 0.0

    def warm_up(self) -> None:
        copy.deepcopy(self.control).update(0.0, 0.0, 0.0)

    def tick_inputs(self) -> Sequence[Input]:
        # tick n: the n-th wheel_speed, current_ref and plant_state, and the n-th
        # vehicle_speed (held, ratio 1); paced: each current_ref with the latest of the others
        g = self.guard
        return (Input("wheel_speed", Float64, scalar_decoder(g, "wheel_speed"), initial=0.0),
                Input("vehicle_speed", Float64, scalar_decoder(g, "vehicle_speed"),
                      take=self._take_vehicle_speed),
                Input("current_ref", Float64, scalar_decoder(g, "current_ref"), trigger=True),
                Input("plant_state", Float64MultiArray, self._plant_state,
                      initial=(0.0, 0.0, 0.0)))

    def step(self, w: float, demand: float, measured: tuple[float, ...]) -> None:
        """One speed-loop tick: wheel speed w [rad/s], demand [A], the plant_state
        measurements (slip, tire force [N], front load [N]); the latest vehicle speed."""
        if self.active:
            self.publish(float64_bytes(self.control.update(demand, w, self.v, *measured)))
        else:
            self.answer_safe()

    def make_ready(self, publisher: Publisher, subscriptions: Mapping[str, Subscription],
                   ) -> OutputsMatched:
        # the recorder takes traction_ref once it sees this publisher (an optional topic)
        return _InputsReady(self, {"traction_ref": publisher}, self.values["extra_subscribers"],
                            subscriptions)

    def answers_allowed(self, topic: str) -> int | None:
        """Conformance of a user's node upstream: ``current_ref`` messages allowed so far, one
        per speed tick begun (at most one beyond those answered here)."""
        return self.ticks.tick + 1 if topic == "current_ref" else None

    def answer_floor(self, topic: str) -> str | None:
        """The input of a user's speed_pi's tick that this node reads too: no current_ref of
        tick n is older than the n-th ``wheel_speed`` (the plant publishes it before the
        other speed-loop topics; :meth:`halfev_ros.nodes.pinning.ProducerPins._conformance`)."""
        return "wheel_speed" if topic == "current_ref" else None

    def reactivate(self) -> None:
        # the slip PI unrestricted again, as at the first activation
        self.control.pi.reset(self.control.pi.p[P_MAX])

    def retune(self, v: Mapping[str, Any]) -> None:
        self.control.configure(v)
        self.control.pi.p[P_MAX] = v["current_limit"]

    def _plant_state(self, data: bytes) -> tuple[float, ...]:
        values = self.read_state(data)
        if values is None or not all(x * 0.0 == 0.0 for x in values):
            self.guard.reject("plant_state", "expected the labelled, finite values "
                              f"{list(MEASURED)}: no slip estimate this tick")
            values = (0.0, 0.0, 0.0)   # no point to fit: the estimate says dry
        return values

    def _take_vehicle_speed(self, v: float) -> None:
        self.v = v


main = functools.partial(main_for, TractionNode)   # the node executable's main(args=None)


if __name__ == "__main__":
    raise SystemExit(main())
