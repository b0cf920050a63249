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

import functools
from collections.abc import Mapping, Sequence
from typing import Any

from std_msgs.msg import Float64, Float64MultiArray, UInt8MultiArray

from halfev_ros.config.params import loop_ratio, tick_period_ns
from halfev_ros.contract import OPEN_BRIDGE
from halfev_ros.io.cdr.topics import duty_bytes
from halfev_ros.model.control.pi import current_controller, current_pi_sample
from halfev_ros.nodes.process import main_for
from halfev_ros.nodes.tick import Input, TickNode, hall_decoder, scalar_decoder


class CurrentPINode(TickNode):
    """The pair-current PI (:func:`halfev_ros.model.control.pi.current_pi_sample`)."""

    node_name = "current_pi"
    output = ("duty", Float64)
    safe_output = "duty NaN: the bridge open, all six switches off"
    safe_bytes = duty_bytes(OPEN_BRIDGE)

    def configure_law(self, v: Mapping[str, Any]) -> None:
        self.ratio = loop_ratio(v)
        self.pi = current_controller(v, tick_period_ns(v) / 1e9)
        self.pi.reset(v["initial_integral"])
        self._pi_state, self._pi_p = self.pi.state, self.pi.p   # updated in place by set_gains
        self.i_ref = 0.0
        self.reference_topic = v["reference_topic"]

    def warm_up(self) -> None:
        current_pi_sample(self._pi_state.copy(), self._pi_p.copy(), 4, 0.0, 0.0, 0.0, 0.0)

    def tick_inputs(self) -> Sequence[Input]:
        # tick n: the n-th hall and phase_currents; every ratio-th tick also the next
        # current_ref (paced: the latest hall with each phase_currents)
        g = self.guard
        return (Input("hall", UInt8MultiArray, hall_decoder(g), initial=0),
                Input("phase_currents", Float64MultiArray, g.phase_currents, trigger=True),
                Input(self.reference_topic, Float64, scalar_decoder(g, self.reference_topic),
                      every=self.ratio, take=self._take_current_ref))

    def step(self, code: int, currents: tuple[float, float, float]) -> None:
        """One tick: the duty of the pair current under (Hall code, phase currents [A])."""
        if self.active:
            ia, ib, ic = currents
            self.publish(duty_bytes(
                current_pi_sample(self._pi_state, self._pi_p, code, ia, ib, ic, self.i_ref)))
        else:
            self.answer_safe()

    def ready_settings(self) -> dict[str, bool]:
        return {"traction": self.reference_topic == "traction_ref"}

    def answers_allowed(self, topic: str) -> int | None:
        """Conformance of a user's node upstream: messages of ``topic`` allowed so far, one
        per speed-loop tick begun (:meth:`halfev_ros.nodes.pinning.ProducerPins`); the plant
        has begun at most one current tick beyond those answered here."""
        if topic == self.reference_topic:
            return self.ticks.tick // self.ratio + 1
        return None

    def answer_output(self, topic: str) -> str | None:
        """The method that sends this node's answer (a duty): the speed loop's next tick
        begins after the last duty of the period (the second-answer time rule)."""
        return "publish" if topic == self.reference_topic else None

    def reactivate(self) -> None:
        self.pi.reset(0.0)   # bumpless: from the open bridge, nothing wound up meanwhile

    def retune(self, v: Mapping[str, Any]) -> None:
        self.pi.set_gains(v["kp"], v["ki"], v["back_calculation_gain"])

    def _take_current_ref(self, value: float) -> None:
        self.i_ref = value


main = functools.partial(main_for, CurrentPINode)   # the node executable's main(args=None)


if __name__ == "__main__":
    raise SystemExit(main())
