"""Commutation node: (Hall code, duty) -> the six switch commands on ``gates``.

Six-step decode table of :mod:`halfev_ros.model.control.commutation`: the high phase's
upper switch at duty (1+u)/2 and lower at (1-u)/2, the reverse on the low
phase, the third leg off; invalid Hall codes (000, 111) open all switches.
In lockstep the n-th ``hall`` and n-th ``duty`` form tick n; in paced mode
each ``hall`` message is answered with the latest duty.
"""

import numpy as np
from std_msgs.msg import Float64, Float64MultiArray, UInt8MultiArray

from halfev_ros.model.control.commutation import decode_gates
from halfev_ros.nodes.common import HalfevNode, TickQueues, TICK_QOS, main_for, mode_spec, timeout_spec
from halfev_ros.nodes.ready import ReadyAnnouncer, ready_spec
from halfev_ros.nodes.guard import InputGuard
from halfev_ros.nodes import wire
from halfev_ros.nodes.wire import ENCAPSULATION, HALL_CODE, float64_fast

_pack_gates = wire.FLOAT64_ARRAY[6].pack


class CommutationNode(HalfevNode):
    node_name = "commutation"
    schema_name = "commutation"

    def __init__(self, **kwargs):
        super().__init__("commutation", {"mode": mode_spec(), "input_timeout": timeout_spec(),
                                         "extra_subscribers": ready_spec()}, **kwargs)
        self.lockstep = self.values["mode"] == "lockstep"
        self.queues = TickQueues("hall", "duty")
        self.halls, self.duties = self.queues.hall, self.queues.duty
        self.guard = InputGuard(self)
        self.code = 0
        self.u = 0.0
        self.tick = 0
        self.gates = np.zeros(6)
        self.pub = self.create_publisher(Float64MultiArray, "gates", TICK_QOS)
        self._publish = wire.raw_publish(self.pub)
        self.ready = ReadyAnnouncer(self, {"gates": self.pub}, self.values["extra_subscribers"])
        self.create_subscription(UInt8MultiArray, "hall", self.on_hall, TICK_QOS, raw=True)
        self.create_subscription(Float64, "duty", self.on_duty, TICK_QOS, raw=True)
        if self.lockstep:
            self.guard.watch(self.queues, self._missing, self.values["input_timeout"])

    def _missing(self):
        return ("duty", "current_pi") if self.queues.ready("hall") else ("hall", "plant")

    def on_hall(self, data):
        code = HALL_CODE.get(data)
        if code is None:
            code = self.guard.hall_code(wire.uint8_values(data))
        if self.lockstep:
            self.halls.append(code)
            if self.duties:
                self.process()
        else:
            self.code = code
            self.step(code, self.u)

    def on_duty(self, data):
        u = float64_fast(data)
        if u is None or not -1.0 <= u <= 1.0:   # (NaN fails the comparison too)
            u = self.guard.scalar(wire.float64_value(data), "duty", 0.0, -1.0, 1.0)
        if self.lockstep:
            self.duties.append(u)
            if self.halls:
                self.process()
        else:
            self.u = u

    def process(self):
        halls, duties = self.halls, self.duties
        while halls and duties:
            self.step(halls.popleft(), duties.popleft())
            self.tick += 1

    def step(self, code, u):
        gates = self.gates
        decode_gates(code, u, gates)
        self._publish(_pack_gates(ENCAPSULATION, 0, 0, 6, 0, *gates.tolist()))


def main(args=None):
    return main_for(CommutationNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
