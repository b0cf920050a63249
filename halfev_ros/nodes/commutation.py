# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Commutation node: (Hall code, duty) -> the six switch commands on ``gates``.

Six-step decode table of :mod:`halfev_ros.model.control.commutation`: the high phase's
upper switch at duty (1+u)/2 and lower at (1-u)/2, the reverse on the low
phase, the third leg off; invalid Hall codes (000, 111) open all switches.
A duty of NaN (:data:`halfev_ros.contract.OPEN_BRIDGE`, what an inactive current_pi sends)
opens all six switches too; a rejected duty (malformed, infinite, outside [-1, 1]) is
replaced by it. In lockstep the n-th ``hall`` and n-th ``duty`` form tick n; in paced mode
each ``hall`` message is answered with the latest duty. Inactive (lifecycle), every
tick is answered with all six switches off.

With ``overlap`` (overlapping commutation, ``commutation.overlap_gates``) the node also
reads ``phase_currents``: the outgoing leg is PWM-ed while its current lasts, from the
measured currents and the machine constants (``emf_constant``, ``phase_resistance``,
``phase_inductance``, ``pole_pairs``, ``dc_voltage``: the plant's, which halfev-launch
passes). In lockstep the n-th ``hall``, ``duty`` and ``phase_currents`` then form tick n;
in paced mode the latest currents go with each ``hall``.
"""

import numpy as np
from std_msgs.msg import Float64, Float64MultiArray, UInt8MultiArray

from halfev_ros.config.params import tick_period_ns
from halfev_ros.contract import OPEN_BRIDGE
from halfev_ros.io.cdr.topics import duty_from_bytes, gates_bytes, hall_code_from_bytes
from halfev_ros.model.control.commutation import (
    N_OVERLAP_STATE,
    decode_gates,
    overlap_gates,
    overlap_parameters,
)
from halfev_ros.nodes.backpressure import held_publish
from halfev_ros.nodes.common import TICK_QOS, HalfevNode, main_for
from halfev_ros.nodes.decode import float64_data, uint8_data
from halfev_ros.nodes.guard import InputGuard
from halfev_ros.nodes.lockstep import Lockstep
from halfev_ros.nodes.pinning import ProducerPins
from halfev_ros.nodes.ready import OutputsMatched, controller_schema, declare_external_roles


class CommutationNode(HalfevNode):
    node_name = "commutation"
    schema_name = "commutation"
    safe_output = "all six switches off"

    def __init__(self, **kwargs):
        super().__init__("commutation", controller_schema(),
                         **kwargs)
        self.external_roles = declare_external_roles(self)   # readers at activation

    def configure(self):
        v = self.values
        self.lockstep = v["mode"] == "lockstep"
        self.overlap = v["overlap"]
        if self.overlap:   # tick n: the n-th hall, duty and phase_currents
            self.ticks = Lockstep(self.step_overlap, ("hall", "duty", "phase_currents"))
            self.put_currents = self.ticks.input("phase_currents")
            self.op = overlap_parameters(v["emf_constant"], v["phase_resistance"],
                                         v["phase_inductance"], v["pole_pairs"],
                                         tick_period_ns(v) / 1e9, v["dc_voltage"])
            self.os = np.zeros(N_OVERLAP_STATE)   # the law's state: zero at the first tick
            self.currents = (0.0, 0.0, 0.0)
            # compile (or load) before the first tick, so no tick waits for it
            overlap_gates(4, 0.0, 0.0, 0.0, 0.0, np.zeros(6), self.op,
                          np.zeros(N_OVERLAP_STATE))
        else:
            self.ticks = Lockstep(self.step, ("hall", "duty"))
        self.put_hall, self.put_duty = self.ticks.input("hall"), self.ticks.input("duty")
        self.guard = InputGuard(self)
        self.code = 0
        self.u = OPEN_BRIDGE   # paced: the bridge stays open until a duty arrives
        self.gates = np.zeros(6)
        self.pub = self.create_publisher(Float64MultiArray, "gates", TICK_QOS)
        self._publish = held_publish(self, self.pub, "gates")
        self.ready = OutputsMatched(self, {"gates": self.pub}, self.values["extra_subscribers"])
        self.pins = ProducerPins(self, self.lockstep)
        self.pins.subscribe(UInt8MultiArray, "hall", self.on_hall)
        self.pins.subscribe(Float64, "duty", self.on_duty)
        if self.overlap:
            self.pins.subscribe(Float64MultiArray, "phase_currents", self.on_currents)
        if self.lockstep:
            self.guard.watch(self.ticks, self._missing, self.values["input_timeout"])

    def activate(self):
        self.ready.wait(self.values["activate_timeout"])
        if self.overlap and self.activations:   # the ticks while inactive went unseen
            self.os[:] = 0.0

    def deactivate(self):
        self.gates[:] = 0.0   # every switch off until activated again

    def on_values_changed(self, values):
        self.pins.update_validity()

    def answers_allowed(self, topic):
        """Conformance of a user's node upstream: ``duty`` messages allowed so far, one per
        current tick begun (at most one beyond those answered here)."""
        return self.ticks.tick + 1 if topic == "duty" else None

    def answer_floor(self, topic):
        """The input of a user's current_pi's tick that this node reads too: no duty of tick
        n is older than the n-th ``hall`` (:meth:`halfev_ros.nodes.pinning.ProducerPins.
        _conformance`)."""
        return "hall" if topic == "duty" else None

    @property
    def tick(self):
        """Lockstep ticks answered so far."""
        return self.ticks.tick

    def _missing(self):
        if not self.ticks.ready("hall"):
            return "hall", "plant"
        if self.overlap and not self.ticks.ready("phase_currents"):
            return "phase_currents", "plant"
        return "duty", "current_pi"

    # receive -> decode (one lookup or unpack; anything else through the guard, which applies
    # the safe value and counts the rejection) -> the tick's pairing, or the latest value (paced)
    def on_hall(self, data):
        code = hall_code_from_bytes(data)
        if code is None:
            code = self.guard.hall_code(uint8_data(data))
        if self.lockstep:
            self.put_hall(code)
            return
        self.code = code
        if self.overlap:
            self.step_overlap(code, self.u, self.currents)
        else:
            self.step(code, self.u)

    def on_duty(self, data):
        u = duty_from_bytes(data)
        if u is None or not -1.0 <= u <= 1.0:   # (NaN fails the comparison too)
            u = self._unusual_duty(data)
        if self.lockstep:
            self.put_duty(u)
        else:
            self.u = u

    def _unusual_duty(self, data):
        """NaN: the open-bridge command, taken as sent; anything else that is not a duty in
        [-1, 1] is rejected (counted, WARN) and opens the bridge as well."""
        u = float64_data(data)
        if u is not None and u != u:
            return OPEN_BRIDGE
        return self.guard.scalar(u, "duty", OPEN_BRIDGE, -1.0, 1.0)

    def on_currents(self, data):
        currents = self.guard.phase_currents(data)
        if self.lockstep:
            self.put_currents(currents)
        else:
            self.currents = currents

    def step(self, code, u):
        """One tick: the six switch duties of (Hall code, duty) on ``gates`` (inactive: all
        off)."""
        gates = self.gates
        if self.active:
            decode_gates(code, u, gates)
        else:
            self.inactive_ticks += 1
        self._publish(gates_bytes(*gates.tolist()))

    def step_overlap(self, code, u, currents):
        """One tick with the overlap law: the six switch duties of (Hall code, duty, phase
        currents [A]) on ``gates`` (inactive: all off)."""
        gates = self.gates
        if self.active:
            ia, ib, ic = currents
            overlap_gates(code, u, ia, ib, ic, gates, self.op, self.os)
        else:
            self.inactive_ticks += 1
        self._publish(gates_bytes(*gates.tolist()))


def main(args=None):
    return main_for(CommutationNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
