# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Speed PI node: wheel speed vs reference -> ``current_ref``.

The reference is the driver's vehicle speed ``speed_ref`` [m/s], tracked as
the wheel speed ``w_ref = v_ref / wheel_radius`` [rad/s] against
``wheel_speed``. Output: the pair-current reference [A], limited to
+-current_limit. Lockstep pairs the n-th ``wheel_speed`` with the n-th
``speed_ref``; paced mode answers every ``wheel_speed`` with the latest
reference.
"""

from std_msgs.msg import Float64

from halfev_ros.config.params import loop_ratio, tick_period_ns
from halfev_ros.io.cdr.message import float64_bytes, float64_from_bytes
from halfev_ros.model.control.pi import P_MAX, P_MIN, speed_controller
from halfev_ros.nodes.common import (HalfevNode, TICK_QOS, main_for, mode_spec,
                                     timeout_spec)
from halfev_ros.nodes.decode import float64_data
from halfev_ros.nodes.guard import InputGuard
from halfev_ros.nodes.lockstep import Lockstep
from halfev_ros.nodes.backpressure import held_publish
from halfev_ros.nodes.pinning import ProducerPins, tick_io_schema
from halfev_ros.nodes.ready import ReadyAnnouncer, ready_spec


class SpeedPINode(HalfevNode):
    node_name = "speed_pi"
    schema_name = "speed_pi"

    def __init__(self, **kwargs):
        super().__init__("speed_pi", {"mode": mode_spec(), "input_timeout": timeout_spec(),
                                      "extra_subscribers": ready_spec(), **tick_io_schema()},
                         **kwargs)
        v = self.values
        self.pi = speed_controller(v, loop_ratio(v) * tick_period_ns(v) / 1e9)
        self.pi.reset(v["initial_integral"])
        self.radius = v["wheel_radius"]
        self.lockstep = v["mode"] == "lockstep"
        self.ticks = Lockstep(self.step, ("wheel_speed", "speed_ref"))
        self.put_wheel_speed = self.ticks.input("wheel_speed")
        self.put_speed_ref = self.ticks.input("speed_ref")
        self.guard = InputGuard(self)
        self.v_ref = 0.0
        self.pub = self.create_publisher(Float64, "current_ref", TICK_QOS)
        self._publish = held_publish(self, self.pub, "current_ref")
        self.ready = ReadyAnnouncer(self, {"current_ref": self.pub}, v["extra_subscribers"])
        self.pins = ProducerPins(self, self.lockstep)
        self.pins.subscribe(Float64, "wheel_speed", self.on_wheel_speed)
        self.pins.subscribe(Float64, "speed_ref", self.on_speed_ref)
        if self.lockstep:
            self.guard.watch(self.ticks, self._missing, v["input_timeout"])

    @property
    def tick(self):
        """Lockstep ticks answered so far."""
        return self.ticks.tick

    def on_values_changed(self, v):
        self.pins.update_validity()
        self.pi.set_gains(v["kp"], v["ki"], v["back_calculation_gain"])
        self.pi.p[P_MIN], self.pi.p[P_MAX] = -v["current_limit"], v["current_limit"]

    def _missing(self):
        if self.ticks.ready("wheel_speed"):
            return "speed_ref", "driver"
        return "wheel_speed", "plant"

    # receive -> decode -> check (non-finite: the guard's safe value 0, counted) -> the tick's
    # pairing, or the latest value (paced)
    def on_wheel_speed(self, data):
        w = float64_from_bytes(data)
        w = self.guard.scalar(float64_data(data) if w is None else w, "wheel_speed", 0.0)
        if self.lockstep:
            self.put_wheel_speed(w)
        else:
            self.step(w, self.v_ref)

    def on_speed_ref(self, data):
        v = float64_from_bytes(data)
        v = self.guard.scalar(float64_data(data) if v is None else v, "speed_ref", 0.0)
        if self.lockstep:
            self.put_speed_ref(v)
        else:
            self.v_ref = v

    def step(self, w, v_ref):
        """One speed-loop tick: wheel speed w [rad/s], vehicle speed reference v_ref [m/s]."""
        self._publish(float64_bytes(self.pi.update(v_ref / self.radius - w)))


def main(args=None):
    return main_for(SpeedPINode, args)


if __name__ == "__main__":
    raise SystemExit(main())
