# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Speed PI node: wheel or vehicle speed vs reference -> ``current_ref``.

The reference is the driver's vehicle speed ``speed_ref`` [m/s], tracked as the wheel speed
``v_ref / wheel_radius`` [rad/s] against ``wheel_speed`` (``feedback: wheel``) or as the
vehicle speed against ``vehicle_speed`` (``feedback: vehicle``), with ramp feedforward
(``model.control.speed``); output limited to +-current_limit [A]. Lockstep pairs the n-th
feedback speed with the n-th ``speed_ref``; behind traction control the integrator step of
tick n waits for the n-th ``traction_ref`` (paired with tick n + 1). Inactive: 0 A, nothing
integrates; activated again from integral 0. Details: docs/nodes.md.
"""

import copy
import functools
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from std_msgs.msg import Float64

from halfev_ros.io.cdr.message import float64_bytes
from halfev_ros.model.control.pi import P_MAX, P_MIN
from halfev_ros.model.control.speed import SpeedLoop
from halfev_ros.nodes.process import main_for
from halfev_ros.nodes.tick import Input, TickNode, scalar_decoder, speed_loop_period


class SpeedPINode(TickNode):
    """The speed PI with ramp feedforward (:class:`halfev_ros.model.control.speed.SpeedLoop`),
    on the wheel or the vehicle speed."""

    node_name = "speed_pi"
    output = ("current_ref", Float64)
    safe_output = "current_ref 0 A"

    def configure_law(self, v: Mapping[str, Any]) -> None:
        self.loop = SpeedLoop(v, speed_loop_period(v), v["wheel_radius"])
        self.pi = self.loop.pi
        self.pi.reset(v["initial_integral"])
        self.vehicle_feedback = v["feedback"] == "vehicle"
        # the role's inputs under its feedback (contract.needed_inputs): the feedback speed
        # and speed_ref; the other speed is not subscribed
        self.feedback_topic = "vehicle_speed" if self.vehicle_feedback else "wheel_speed"
        self.limiter = v["limiter_topic"]

    def warm_up(self) -> None:
        loop = copy.deepcopy(self.loop)
        loop.update(0.0, 0.0, 0.0)
        loop.demand(0.0, 0.0, 0.0)
        loop.settle(0.0)

    def tick_inputs(self) -> Sequence[Input]:
        # tick n: the n-th feedback speed and speed_ref; behind a limiter tick n + 1 also
        # the n-th applied current (tick 0: nothing to settle); paced: each feedback speed
        # with the latest reference, an applied current settles as it comes
        g = self.guard
        inputs = [Input(self.feedback_topic, Float64, scalar_decoder(g, self.feedback_topic),
                        trigger=True, initial=0.0),
                  Input("speed_ref", Float64, scalar_decoder(g, "speed_ref"), initial=0.0)]
        if self.limiter:
            # non-finite: 0 A, which lets the integrator step only towards it
            inputs.append(Input(self.limiter, Float64, scalar_decoder(g, self.limiter),
                                paced=self._settle, prime=0.0))
        return inputs

    def step(self, w: float, v_ref: float, v: float = 0.0) -> None:
        """One speed-loop tick: wheel speed w [rad/s], vehicle speed reference v_ref [m/s],
        vehicle speed v [m/s] (used with vehicle feedback)."""
        if not self.active:
            self.answer_safe()
        elif self.limiter:   # the integrator waits for what the limiter lets through
            self.publish(float64_bytes(self.loop.demand(v_ref, w, v)))
        else:
            self.publish(float64_bytes(self.loop.update(v_ref, w, v)))

    def ready_settings(self) -> dict[str, bool]:
        return {"traction": bool(self.limiter)}

    def stepper(self) -> Callable[..., None]:
        return self._tick_vehicle if self.vehicle_feedback else self._tick_wheel

    def answers_allowed(self, topic: str) -> int | None:
        """Conformance of a user's driver upstream (:class:`halfev_ros.nodes.pinning.
        ProducerPins`): ``speed_ref`` messages allowed so far, one per speed tick begun (the
        plant begins at most one beyond those answered here). A user's traction node is
        checked by current_pi, its other reader (one line per misbehaviour)."""
        return self.ticks.tick + 1 if topic == "speed_ref" else None

    def answer_floor(self, topic: str) -> str | None:
        """The input of a user's driver's tick that this node reads too: the plant publishes
        the feedback speed before wheel_state, so no speed_ref of tick n is older than the
        n-th feedback speed (:meth:`halfev_ros.nodes.pinning.ProducerPins._conformance`)."""
        return self.feedback_topic if topic == "speed_ref" else None

    def reactivate(self) -> None:
        # bumpless: from the safe 0 A, no slope from before the pause
        self.pi.reset(0.0)
        self.loop.state[:] = 0.0

    def retune(self, v: Mapping[str, Any]) -> None:
        self.pi.set_gains(v["kp"], v["ki"], v["back_calculation_gain"])
        self.pi.p[P_MIN], self.pi.p[P_MAX] = -v["current_limit"], v["current_limit"]
        self.loop.configure(v)

    def _settle(self, applied: float) -> None:
        if self.active:
            self.loop.settle(applied)

    # the feedback speed: wheel [rad/s] or vehicle [m/s]; the law reads only its own
    def _tick_wheel(self, w: float, v_ref: float, applied: float | None = None) -> None:
        if applied is not None and self.active:
            self.loop.settle(applied)
        self.step(w, v_ref)

    def _tick_vehicle(self, v: float, v_ref: float, applied: float | None = None) -> None:
        if applied is not None and self.active:
            self.loop.settle(applied)
        self.step(0.0, v_ref, v)


main = functools.partial(main_for, SpeedPINode)   # the node executable's main(args=None)


if __name__ == "__main__":
    raise SystemExit(main())
