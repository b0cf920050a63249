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

Details: docs/nodes.md.
"""

import functools
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
from std_msgs.msg import Float64, Float64MultiArray, UInt8MultiArray

from halfev_ros.config.params import tick_period_ns
from halfev_ros.contract import OPEN_BRIDGE
from halfev_ros.io.cdr.topics import duty_from_bytes, gates_bytes
from halfev_ros.model.control.commutation import (
    N_OVERLAP_STATE,
    decode_gates,
    overlap_gates,
    overlap_parameters,
)
from halfev_ros.nodes.decode import float64_data
from halfev_ros.nodes.process import main_for
from halfev_ros.nodes.tick import Input, TickNode, hall_decoder


class CommutationNode(TickNode):
    """Six-step (or overlapping) commutation of the duty by the Hall code."""

    node_name = "commutation"
    output = ("gates", Float64MultiArray)
    safe_output = "all six switches off"
    safe_bytes = gates_bytes(*(0.0,) * 6)

    def configure_law(self, v: Mapping[str, Any]) -> None:
        self.overlap = v["overlap"]
        if self.overlap:
            self.op = overlap_parameters(v["emf_constant"], v["phase_resistance"],
                                         v["phase_inductance"], v["pole_pairs"],
                                         tick_period_ns(v) / 1e9, v["dc_voltage"])
            self.os = np.zeros(N_OVERLAP_STATE)   # the law's state: zero at the first tick
        self.gates = np.zeros(6)

    def stepper(self) -> Callable[..., None]:
        return self.step_overlap if self.overlap else self.step

    def warm_up(self) -> None:
        if self.overlap:
            overlap_gates(4, 0.0, 0.0, 0.0, 0.0, np.zeros(6), self.op.copy(),
                          np.zeros(N_OVERLAP_STATE))
        else:
            decode_gates(4, 0.0, np.zeros(6))

    def tick_inputs(self) -> Sequence[Input]:
        # tick n: the n-th hall and duty (and phase_currents with overlap); paced: each hall
        # with the latest duty (the bridge open until one arrives) and currents
        inputs = [Input("hall", UInt8MultiArray, hall_decoder(self.guard), trigger=True),
                  Input("duty", Float64, self._duty, initial=OPEN_BRIDGE)]
        if self.overlap:
            inputs.append(Input("phase_currents", Float64MultiArray, self.guard.phase_currents,
                                initial=(0.0, 0.0, 0.0)))
        return inputs

    def step(self, code: int, u: float) -> None:
        """One tick: the six switch duties of (Hall code, duty) on ``gates`` (inactive: all
        off)."""
        if self.active:
            gates = self.gates
            decode_gates(code, u, gates)
            self.publish(gates_bytes(*gates.tolist()))
        else:
            self.answer_safe()

    def step_overlap(self, code: int, u: float, currents: tuple[float, float, float]) -> None:
        """One tick with the overlap law: the six switch duties of (Hall code, duty, phase
        currents [A]) on ``gates`` (inactive: all off)."""
        if self.active:
            gates = self.gates
            ia, ib, ic = currents
            overlap_gates(code, u, ia, ib, ic, gates, self.op, self.os)
            self.publish(gates_bytes(*gates.tolist()))
        else:
            self.answer_safe()

    def reactivate(self) -> None:
        if self.overlap:   # the ticks while inactive went unseen
            self.os[:] = 0.0

    def deactivate(self) -> None:
        self.gates[:] = 0.0   # every switch off until activated again

    def answers_allowed(self, topic: str) -> int | None:
        """Conformance of a user's node upstream: ``duty`` messages allowed so far, one per
        current tick begun (at most one beyond those answered here)."""
        return self.ticks.tick + 1 if topic == "duty" else None

    def answer_floor(self, topic: str) -> str | None:
        """The input of a user's current_pi's tick that this node reads too: no duty of tick
        n is older than the n-th ``hall`` (:meth:`halfev_ros.nodes.pinning.ProducerPins.
        _conformance`)."""
        return "hall" if topic == "duty" else None

    def _duty(self, data: bytes) -> float:
        u = duty_from_bytes(data)
        if u is None or not -1.0 <= u <= 1.0:   # (NaN fails the comparison too)
            u = self._unusual_duty(data)
        return u

    def _unusual_duty(self, data: bytes) -> float:
        """NaN: the open-bridge command, taken as sent; anything else that is not a duty in
        [-1, 1] is rejected (counted, WARN) and opens the bridge as well."""
        u = float64_data(data)
        if u is not None and u != u:
            return OPEN_BRIDGE
        return self.guard.scalar(u, "duty", OPEN_BRIDGE, -1.0, 1.0)


main = functools.partial(main_for, CommutationNode)   # the node executable's main(args=None)


if __name__ == "__main__":
    raise SystemExit(main())
