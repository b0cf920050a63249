# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Speed PI node: wheel or vehicle speed vs reference -> ``current_ref``.

The reference is the driver's vehicle speed ``speed_ref`` [m/s], tracked as
the wheel speed ``w_ref = v_ref / wheel_radius`` [rad/s] against
``wheel_speed`` (``feedback: wheel``) or as the vehicle speed against
``vehicle_speed`` (``feedback: vehicle``: the free rear wheel's speed). The ramp
feedforward takes the reference's slope from successive ``speed_ref`` values
(``model.control.speed``). Output: the pair-current reference [A], limited to
+-current_limit. The node subscribes to its role's inputs only
(:func:`halfev_ros.contract.needed_inputs`): the feedback speed (``wheel_speed`` or
``vehicle_speed``) and ``speed_ref``. Lockstep pairs the n-th feedback speed with the
n-th ``speed_ref``; paced mode answers every feedback speed with the latest reference. Behind
traction control (``limiter_topic: traction_ref``) the integrator step of tick n waits for the
n-th ``traction_ref``, the current that went on (``speed.speed_pi_settle``): lockstep pairs it
with tick n + 1, paced mode takes it as it comes. Inactive
(lifecycle), every tick is answered with 0 A and nothing integrates; activated again the PI
starts from integral 0 and the ramp feedforward from a fresh reference slope.
"""

from std_msgs.msg import Float64

from halfev_ros.config.params import loop_ratio, tick_period_ns
from halfev_ros.io.cdr.message import float64_bytes, float64_from_bytes
from halfev_ros.model.control.pi import P_MAX, P_MIN
from halfev_ros.model.control.speed import SpeedLoop
from halfev_ros.nodes.backpressure import held_publish
from halfev_ros.nodes.common import TICK_QOS, HalfevNode, main_for
from halfev_ros.nodes.decode import float64_data
from halfev_ros.nodes.guard import InputGuard
from halfev_ros.nodes.lockstep import Lockstep
from halfev_ros.nodes.pinning import ProducerPins
from halfev_ros.nodes.ready import OutputsMatched, controller_schema, declare_external_roles


class SpeedPINode(HalfevNode):
    node_name = "speed_pi"
    schema_name = "speed_pi"
    safe_output = "current_ref 0 A"

    def __init__(self, **kwargs):
        super().__init__("speed_pi", controller_schema(),
                         **kwargs)
        self.external_roles = declare_external_roles(self)   # readers at activation

    def configure(self):
        v = self.values
        self.loop = SpeedLoop(v, loop_ratio(v) * tick_period_ns(v) / 1e9, v["wheel_radius"])
        self.pi = self.loop.pi
        self.loop.update(0.0, 0.0, 0.0)   # compile (or load) before the first tick
        self.loop.demand(0.0, 0.0, 0.0)
        self.loop.settle(0.0)
        self.loop.state[:] = 0.0
        self.pi.reset(v["initial_integral"])
        self.lockstep = v["mode"] == "lockstep"
        self.vehicle_feedback = v["feedback"] == "vehicle"
        # the role's inputs under its feedback (contract.needed_inputs): the feedback speed and
        # speed_ref, paired tick by tick; the other speed is not subscribed
        self.feedback_topic = "vehicle_speed" if self.vehicle_feedback else "wheel_speed"
        # behind a limiter tick n + 1 starts with the n-th applied current (none before tick 0)
        self.limiter = v["limiter_topic"]
        topics = (self.feedback_topic, "speed_ref") + ((self.limiter,) if self.limiter else ())
        self.ticks = Lockstep(self._tick, topics)
        if self.limiter:
            self.ticks.prime(self.limiter, 0.0)   # tick 0: nothing to settle
        self.put_feedback = self.ticks.input(self.feedback_topic)
        self.put_speed_ref = self.ticks.input("speed_ref")
        self.guard = InputGuard(self)
        self.v_ref = 0.0
        self.pub = self.create_publisher(Float64, "current_ref", TICK_QOS)
        self._publish = held_publish(self, self.pub, "current_ref")
        self.ready = OutputsMatched(self, {"current_ref": self.pub}, v["extra_subscribers"],
                                    settings={"traction": bool(self.limiter)})
        self.pins = ProducerPins(self, self.lockstep)
        on_feedback = self.on_vehicle_speed if self.vehicle_feedback else self.on_wheel_speed
        self.pins.subscribe(Float64, self.feedback_topic, on_feedback)
        self.pins.subscribe(Float64, "speed_ref", self.on_speed_ref)
        if self.limiter:
            self.put_applied = self.ticks.input(self.limiter)
            self.pins.subscribe(Float64, self.limiter, self.on_applied)
        if self.lockstep:
            self.guard.watch(self.ticks, self._missing, v["input_timeout"])

    @property
    def tick(self):
        """Lockstep ticks answered so far."""
        return self.ticks.tick

    def answers_allowed(self, topic):
        """Conformance of a user's driver upstream (:class:`halfev_ros.nodes.pinning.
        ProducerPins`): ``speed_ref`` messages allowed so far, one per speed tick begun (the
        plant begins at most one beyond those answered here). A user's traction node is
        checked by current_pi, its other reader (one line per misbehaviour)."""
        return self.ticks.tick + 1 if topic == "speed_ref" else None

    def answer_floor(self, topic):
        """The input of a user's driver's tick that this node reads too: the plant publishes
        the feedback speed before wheel_state, so no speed_ref of tick n is older than the
        n-th feedback speed (:meth:`halfev_ros.nodes.pinning.ProducerPins._conformance`)."""
        return self.feedback_topic if topic == "speed_ref" else None

    def activate(self):
        self.ready.wait(self.values["activate_timeout"])
        if self.activations:   # bumpless: from the safe 0 A, no slope from before the pause
            self.pi.reset(0.0)
            self.loop.state[:] = 0.0

    def on_values_changed(self, v):
        self.pins.update_validity()
        self.pi.set_gains(v["kp"], v["ki"], v["back_calculation_gain"])
        self.pi.p[P_MIN], self.pi.p[P_MAX] = -v["current_limit"], v["current_limit"]
        self.loop.configure(v)

    def _missing(self):
        if not self.ticks.ready(self.feedback_topic):
            return self.feedback_topic, "plant"
        if self.limiter and not self.ticks.ready(self.limiter):
            return self.limiter, "traction"
        return "speed_ref", "driver"

    # receive -> decode -> check (non-finite: the guard's safe value 0, counted) -> the tick's
    # pairing, or the latest value (paced)
    def on_wheel_speed(self, data):
        w = float64_from_bytes(data)
        w = self.guard.scalar(float64_data(data) if w is None else w, "wheel_speed", 0.0)
        if self.lockstep:
            self.put_feedback(w)
        else:
            self.step(w, self.v_ref)

    def on_vehicle_speed(self, data):
        v = float64_from_bytes(data)
        v = self.guard.scalar(float64_data(data) if v is None else v, "vehicle_speed", 0.0)
        if self.lockstep:
            self.put_feedback(v)
        else:
            self.step(0.0, self.v_ref, v)

    def on_speed_ref(self, data):
        v = float64_from_bytes(data)
        v = self.guard.scalar(float64_data(data) if v is None else v, "speed_ref", 0.0)
        if self.lockstep:
            self.put_speed_ref(v)
        else:
            self.v_ref = v

    def on_applied(self, data):
        a = float64_from_bytes(data)
        # non-finite: 0 A, which lets the integrator step only towards it
        a = self.guard.scalar(float64_data(data) if a is None else a, self.limiter, 0.0)
        if self.lockstep:
            self.put_applied(a)
        elif self.active:
            self.loop.settle(a)

    def _tick(self, speed, v_ref, applied=None):
        # the feedback speed: wheel [rad/s] or vehicle [m/s]; the law reads only its own
        if applied is not None and self.active:
            self.loop.settle(applied)
        if self.vehicle_feedback:
            self.step(0.0, v_ref, speed)
        else:
            self.step(speed, v_ref)

    def step(self, w, v_ref, v=0.0):
        """One speed-loop tick: wheel speed w [rad/s], vehicle speed reference v_ref [m/s],
        vehicle speed v [m/s] (used with vehicle feedback)."""
        if not self.active:
            i_ref = 0.0
            self.inactive_ticks += 1
        elif self.limiter:   # the integrator waits for what the limiter lets through
            i_ref = self.loop.demand(v_ref, w, v)
        else:
            i_ref = self.loop.update(v_ref, w, v)
        self._publish(float64_bytes(i_ref))


def main(args=None):
    return main_for(SpeedPINode, args)


if __name__ == "__main__":
    raise SystemExit(main())
