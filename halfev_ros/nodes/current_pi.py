# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Current PI node: pair current from the phase currents and the Hall code -> ``duty``.

Subscribes ``hall`` and ``phase_currents`` (current-loop rate) and
``current_ref`` (speed-loop rate; ``traction_ref`` instead with traction control,
parameter ``reference_topic``); publishes ``duty`` (u in [-1, 1]) once per
current-loop tick. In lockstep the n-th ``hall`` and ``phase_currents``
messages form tick n, and every ``ratio``-th tick (ratio = current/speed loop
rate) also takes the next ``current_ref``. In paced mode it acts on the latest
values at every ``phase_currents`` message. Inactive (lifecycle), every tick is answered
with duty NaN, :data:`halfev_ros.contract.OPEN_BRIDGE` (the commutation opens all six
switches: the motor freewheels through the diodes; duty 0 would short the pair and brake),
counted and reported WARN on ``/diagnostics``; the PI does not integrate and, activated
again, starts from integral 0.
"""

from std_msgs.msg import Float64, Float64MultiArray, UInt8MultiArray

from halfev_ros.config.params import loop_ratio, tick_period_ns
from halfev_ros.contract import OPEN_BRIDGE
from halfev_ros.io.cdr.topics import duty_bytes, hall_code_from_bytes
from halfev_ros.model.control.pi import current_controller, current_pi_sample
from halfev_ros.nodes.backpressure import held_publish
from halfev_ros.nodes.common import TICK_QOS, HalfevNode, main_for
from halfev_ros.nodes.decode import float64_data, uint8_data
from halfev_ros.nodes.guard import InputGuard
from halfev_ros.nodes.lockstep import Lockstep
from halfev_ros.nodes.pinning import ProducerPins
from halfev_ros.nodes.ready import OutputsMatched, controller_schema, declare_external_roles


class CurrentPINode(HalfevNode):
    node_name = "current_pi"
    schema_name = "current_pi"
    safe_output = "duty NaN: the bridge open, all six switches off"

    def __init__(self, **kwargs):
        super().__init__("current_pi", controller_schema(),
                         **kwargs)
        self.external_roles = declare_external_roles(self)   # readers at activation

    def configure(self):
        v = self.values
        self.ratio = loop_ratio(v)
        self.pi = current_controller(v, tick_period_ns(v) / 1e9)
        self.pi.reset(v["initial_integral"])
        self.lockstep = v["mode"] == "lockstep"
        # tick n: the n-th hall and phase_currents; every ratio-th tick also the next current_ref
        self.ticks = Lockstep(self.step, ("hall", "phase_currents"),
                              held=("current_ref", self.ratio, self._take_current_ref))
        self.put_hall = self.ticks.input("hall")
        self.put_currents = self.ticks.input("phase_currents")
        self.put_current_ref = self.ticks.input("current_ref")
        self._pi_state, self._pi_p = self.pi.state, self.pi.p   # updated in place by set_gains
        self.guard = InputGuard(self)
        self.code = 0
        self.i_ref = 0.0
        self.pub = self.create_publisher(Float64, "duty", TICK_QOS)
        self._publish = held_publish(self, self.pub, "duty")
        self.ready = OutputsMatched(self, {"duty": self.pub}, v["extra_subscribers"],
                                    settings={"traction": v["reference_topic"] ==
                                              "traction_ref"})
        self.pins = ProducerPins(self, self.lockstep)
        self.pins.subscribe(UInt8MultiArray, "hall", self.on_hall)
        self.pins.subscribe(Float64MultiArray, "phase_currents", self.on_currents)
        self.reference_topic = v["reference_topic"]
        self.pins.subscribe(Float64, self.reference_topic, self.on_current_ref)
        if self.lockstep:
            self.guard.watch(self.ticks, self._missing, v["input_timeout"])

    def answers_allowed(self, topic):
        """Conformance of a user's node upstream: messages of ``topic`` allowed so far, one
        per speed-loop tick begun (:meth:`halfev_ros.nodes.pinning.ProducerPins`); the plant
        has begun at most one current tick beyond those answered here."""
        if topic == self.reference_topic:
            return self.ticks.tick // self.ratio + 1
        return None

    def answer_output(self, topic):
        """The method that sends this node's answer (a duty): the speed loop's next tick
        begins after the last duty of the period (the second-answer time rule)."""
        return "_publish" if topic == self.reference_topic else None

    @property
    def tick(self):
        """Lockstep ticks answered so far."""
        return self.ticks.tick

    def activate(self):
        self.ready.wait(self.values["activate_timeout"])
        if self.activations:   # bumpless: from the open bridge, nothing wound up meanwhile
            self.pi.reset(0.0)

    def on_values_changed(self, v):
        self.pins.update_validity()
        self.pi.set_gains(v["kp"], v["ki"], v["back_calculation_gain"])

    def _missing(self):
        if self.ticks.ready("hall", "phase_currents"):
            return self.reference_topic, ("traction" if self.reference_topic == "traction_ref"
                                          else "speed_pi")
        if self.ticks.ready("hall"):
            return "phase_currents", "plant"
        return "hall", "plant"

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

    def on_currents(self, data):
        currents = self.guard.phase_currents(data)
        if self.lockstep:
            self.put_currents(currents)
        else:
            self.step(self.code, currents)

    def on_current_ref(self, data):
        value = self.guard.scalar(float64_data(data), self.reference_topic, 0.0)
        if self.lockstep:
            self.put_current_ref(value)
        else:
            self.i_ref = value

    def _take_current_ref(self, value):
        self.i_ref = value

    def step(self, code, currents):
        """One tick: the duty of the pair current under (Hall code, phase currents [A])."""
        if self.active:
            ia, ib, ic = currents
            u = current_pi_sample(self._pi_state, self._pi_p, code, ia, ib, ic, self.i_ref)
        else:
            u = OPEN_BRIDGE
            self.inactive_ticks += 1
        self._publish(duty_bytes(u))


def main(args=None):
    return main_for(CurrentPINode, args)


if __name__ == "__main__":
    raise SystemExit(main())
