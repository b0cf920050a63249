"""Speed PI node: wheel speed vs reference -> ``current_ref``.

The reference is the driver's vehicle speed ``speed_ref`` [m/s], tracked as
the wheel speed ``w_ref = v_ref / wheel_radius`` [rad/s] against
``wheel_speed``. Output: the pair-current reference [A], limited to
+-current_limit. Lockstep pairs the n-th ``wheel_speed`` with the n-th
``speed_ref``; paced mode answers every ``wheel_speed`` with the latest
reference.
"""

from std_msgs.msg import Float64

from halfev_ros.model.control.pi import speed_controller
from halfev_ros.config.params import loop_ratio, tick_period_ns
from halfev_ros.nodes.common import HalfevNode, TickQueues, TICK_QOS, main_for, mode_spec, timeout_spec
from halfev_ros.nodes.ready import ReadyAnnouncer, ready_spec
from halfev_ros.nodes.guard import InputGuard
from halfev_ros.nodes import wire


class SpeedPINode(HalfevNode):
    node_name = "speed_pi"
    schema_name = "speed_pi"

    def __init__(self, **kwargs):
        super().__init__("speed_pi", {"mode": mode_spec(), "input_timeout": timeout_spec(),
                                      "extra_subscribers": ready_spec()}, **kwargs)
        v = self.values
        self.pi = speed_controller(v, loop_ratio(v) * tick_period_ns(v) / 1e9)
        self.pi.reset(v["initial_integral"])
        self.radius = v["wheel_radius"]
        self.lockstep = v["mode"] == "lockstep"
        self.queues = TickQueues("wheel_speed", "speed_ref")
        self.guard = InputGuard(self)
        self.v_ref = 0.0
        self.tick = 0
        self.pub = self.create_publisher(Float64, "current_ref", TICK_QOS)
        self._publish = wire.raw_publish(self.pub)
        self.ready = ReadyAnnouncer(self, {"current_ref": self.pub}, v["extra_subscribers"])
        self.create_subscription(Float64, "wheel_speed", self.on_wheel_speed, TICK_QOS, raw=True)
        self.create_subscription(Float64, "speed_ref", self.on_speed_ref, TICK_QOS, raw=True)
        if self.lockstep:
            self.guard.watch(self.queues, self._missing, v["input_timeout"])

    def on_values_changed(self, v):
        self.pi.set_gains(v["kp"], v["ki"], v["back_calculation_gain"])
        self.pi.p[3] = v["current_limit"]
        self.pi.p[2] = -v["current_limit"]

    def _missing(self):
        return ("speed_ref", "driver") if self.queues.ready("wheel_speed") else ("wheel_speed", "plant")

    def on_wheel_speed(self, data):
        w = self.guard.scalar(wire.float64_value(data), "wheel_speed", 0.0)
        if self.lockstep:
            self.queues.wheel_speed.append(w)
            self.process()
        else:
            self.step(w, self.v_ref)

    def on_speed_ref(self, data):
        v = self.guard.scalar(wire.float64_value(data), "speed_ref", 0.0)
        if self.lockstep:
            self.queues.speed_ref.append(v)
            self.process()
        else:
            self.v_ref = v

    def process(self):
        speeds, refs = self.queues.wheel_speed, self.queues.speed_ref
        while speeds and refs:
            self.step(speeds.popleft(), refs.popleft())
            self.tick += 1

    def step(self, w, v_ref):
        self._publish(wire.float64_bytes(self.pi.update(v_ref / self.radius - w)))


def main(args=None):
    return main_for(SpeedPINode, args)


if __name__ == "__main__":
    raise SystemExit(main())
