"""Current PI node: pair current from the phase currents and the Hall code -> ``duty``.

Subscribes ``hall`` and ``phase_currents`` (current-loop rate) and
``current_ref`` (speed-loop rate); publishes ``duty`` (u in [-1, 1]) once per
current-loop tick. In lockstep the n-th ``hall`` and ``phase_currents``
messages form tick n, and every ``ratio``-th tick (ratio = current/speed loop
rate) also takes the next ``current_ref``. In paced mode it acts on the latest
values at every ``phase_currents`` message.
"""


from std_msgs.msg import Float64, Float64MultiArray, UInt8MultiArray

from halfev_ros.model.control.pi import current_controller, current_pi_sample
from halfev_ros.config.params import loop_ratio, tick_period_ns
from halfev_ros.nodes.common import HalfevNode, TickQueues, TICK_QOS, main_for, mode_spec, timeout_spec
from halfev_ros.nodes.ready import ReadyAnnouncer, ready_spec
from halfev_ros.nodes.guard import InputGuard
from halfev_ros.nodes import wire
from halfev_ros.nodes.wire import ENCAPSULATION, HALL_CODE, float64_triple

_DUTY = wire.FLOAT64


class CurrentPINode(HalfevNode):
    node_name = "current_pi"
    schema_name = "current_pi"

    def __init__(self, **kwargs):
        super().__init__("current_pi", {"mode": mode_spec(), "input_timeout": timeout_spec(),
                                        "extra_subscribers": ready_spec()}, **kwargs)
        v = self.values
        self.ratio = loop_ratio(v)
        self.pi = current_controller(v, tick_period_ns(v) / 1e9)
        self.pi.reset(v["initial_integral"])
        self.lockstep = v["mode"] == "lockstep"
        self.queues = TickQueues("hall", "phase_currents", "current_ref")
        self.halls, self.currents, self.refs = self.queues.hall, self.queues.phase_currents, self.queues.current_ref
        self._pi_state, self._pi_p = self.pi.state, self.pi.p   # updated in place by set_gains
        self.guard = InputGuard(self)
        self.code = 0
        self.i_ref = 0.0
        self.tick = 0
        self.pub = self.create_publisher(Float64, "duty", TICK_QOS)
        self._publish = wire.raw_publish(self.pub)
        self.ready = ReadyAnnouncer(self, {"duty": self.pub}, v["extra_subscribers"])
        self.create_subscription(UInt8MultiArray, "hall", self.on_hall, TICK_QOS, raw=True)
        self.create_subscription(Float64MultiArray, "phase_currents", self.on_currents, TICK_QOS, raw=True)
        self.create_subscription(Float64, "current_ref", self.on_current_ref, TICK_QOS, raw=True)
        if self.lockstep:
            self.guard.watch(self.queues, self._missing, v["input_timeout"])

    def on_values_changed(self, v):
        self.pi.set_gains(v["kp"], v["ki"], v["back_calculation_gain"])

    def _missing(self):
        if self.queues.ready("hall", "phase_currents"):
            return "current_ref", "speed_pi"
        if self.queues.ready("hall"):
            return "phase_currents", "plant"
        return "hall", "plant"

    # The per-message path stays flat: a valid message is decoded by one lookup or unpack; anything
    # else goes through the guard, which applies the safe value and counts the rejection.
    def on_hall(self, data):
        code = HALL_CODE.get(data)
        if code is None:
            code = self.guard.hall_code(wire.uint8_values(data))
        if self.lockstep:
            self.halls.append(code)
            if self.currents:
                self.process()
        else:
            self.code = code

    def on_currents(self, data):
        currents = float64_triple(data)
        if currents is None or (currents[0] + currents[1] + currents[2]) * 0.0 != 0.0:
            currents = self.guard.vector(wire.float64_array_values(data, 3), "phase_currents", 3,
                                         (0.0, 0.0, 0.0))
        if self.lockstep:
            self.currents.append(currents)
            if self.halls:
                self.process()
        else:
            self.step(self.code, currents)

    def on_current_ref(self, data):
        value = self.guard.scalar(wire.float64_value(data), "current_ref", 0.0)
        if self.lockstep:
            self.refs.append(value)
            self.process()
        else:
            self.i_ref = value

    def process(self):
        halls, currents, refs = self.halls, self.currents, self.refs
        while halls and currents:
            if self.tick % self.ratio == 0:
                if not refs:
                    return
                self.i_ref = refs.popleft()
            self.step(halls.popleft(), currents.popleft())
            self.tick += 1

    def step(self, code, currents):
        ia, ib, ic = currents
        u = current_pi_sample(self._pi_state, self._pi_p, code, ia, ib, ic, self.i_ref)
        self._publish(_DUTY.pack(ENCAPSULATION, u))


def main(args=None):
    return main_for(CurrentPINode, args)


if __name__ == "__main__":
    raise SystemExit(main())
