# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Commutation node: (Hall code, duty) -> the six switch commands on ``gates``.

Six-step decode table of :mod:`halfev_ros.model.control.commutation`: the high phase's
upper switch at duty (1+u)/2 and lower at (1-u)/2, the reverse on the low
phase, the third leg off; invalid Hall codes (000, 111) open all switches.
In lockstep the n-th ``hall`` and n-th ``duty`` form tick n; in paced mode
each ``hall`` message is answered with the latest duty.
"""

import numpy as np
from std_msgs.msg import Float64, Float64MultiArray, UInt8MultiArray

from halfev_ros.io.cdr.topics import duty_from_bytes, gates_bytes, hall_code_from_bytes
from halfev_ros.model.control.commutation import decode_gates
from halfev_ros.nodes.common import (HalfevNode, TICK_QOS, main_for, mode_spec,
                                     timeout_spec)
from halfev_ros.nodes.decode import float64_data, uint8_data
from halfev_ros.nodes.guard import InputGuard
from halfev_ros.nodes.lockstep import Lockstep
from halfev_ros.nodes.backpressure import held_publish
from halfev_ros.nodes.pinning import ProducerPins, tick_io_schema
from halfev_ros.nodes.ready import ReadyAnnouncer, ready_spec


class CommutationNode(HalfevNode):
    node_name = "commutation"
    schema_name = "commutation"

    def __init__(self, **kwargs):
        super().__init__("commutation", {"mode": mode_spec(), "input_timeout": timeout_spec(),
                                         "extra_subscribers": ready_spec(), **tick_io_schema()},
                         **kwargs)
        self.lockstep = self.values["mode"] == "lockstep"
        self.ticks = Lockstep(self.step, ("hall", "duty"))
        self.put_hall, self.put_duty = self.ticks.input("hall"), self.ticks.input("duty")
        self.guard = InputGuard(self)
        self.code = 0
        self.u = 0.0
        self.gates = np.zeros(6)
        self.pub = self.create_publisher(Float64MultiArray, "gates", TICK_QOS)
        self._publish = held_publish(self, self.pub, "gates")
        self.ready = ReadyAnnouncer(self, {"gates": self.pub}, self.values["extra_subscribers"])
        self.pins = ProducerPins(self, self.lockstep)
        self.pins.subscribe(UInt8MultiArray, "hall", self.on_hall)
        self.pins.subscribe(Float64, "duty", self.on_duty)
        if self.lockstep:
            self.guard.watch(self.ticks, self._missing, self.values["input_timeout"])

    def on_values_changed(self, values):
        self.pins.update_validity()

    @property
    def tick(self):
        """Lockstep ticks answered so far."""
        return self.ticks.tick

    def _missing(self):
        return ("duty", "current_pi") if self.ticks.ready("hall") else ("hall", "plant")

    # receive -> decode (one lookup or unpack; anything else through the guard, which applies
    # the safe value and counts the rejection) -> the tick's pairing, or the latest value (paced)
    def on_hall(self, data):
        code = hall_code_from_bytes(data)
        if code is None:
            code = self.guard.hall_code(uint8_data(data))
        if self.lockstep:
            self.put_hall(code)
        else:
            self.code = code
            self.step(code, self.u)

    def on_duty(self, data):
        u = duty_from_bytes(data)
        if u is None or not -1.0 <= u <= 1.0:   # (NaN fails the comparison too)
            u = self.guard.scalar(float64_data(data), "duty", 0.0, -1.0, 1.0)
        if self.lockstep:
            self.put_duty(u)
        else:
            self.u = u

    def step(self, code, u):
        """One tick: the six switch duties of (Hall code, duty) on ``gates``."""
        gates = self.gates
        decode_gates(code, u, gates)
        self._publish(gates_bytes(*gates.tolist()))


def main(args=None):
    return main_for(CommutationNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
