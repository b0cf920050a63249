# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""A node around a Python law (:mod:`halfev_ros.laws`): the same class offline
and in the graph, in any role of :data:`halfev_ros.contract.ROLES`.

A plain rclpy node (not managed), as a user's own node would be: it subscribes
to the role's tick inputs (reliable, KEEP_ALL) with their contract types, pairs
the n-th message of each input into tick n (current_pi: every ratio-th tick
also takes the next speed-loop reference, the first current tick of its
period), calls the law's ``step`` with the decoded values and publishes its
answer on the role's output, one per tick. The offline runner calls the law
with the same values in the same order, so graph and offline give the same
trajectory. A law that raises or answers what the role cannot take fails the
node with the one line of :class:`halfev_ros.laws.LawError` and it
answers no more: the run stops (``failure``, ``exit_code``, ``done``).
"""

from collections import deque
from collections.abc import Callable, Mapping
from typing import Any

from rclpy.node import Node
from rclpy.task import Future
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray, UInt8MultiArray

from halfev_ros.config.params import loop_ratio
from halfev_ros.laws import LAW_ROLES, LawError, hall_inputs, new_law
from halfev_ros.nodes.qos import TICK_QOS


def _float(msg: Any) -> float:
    return msg.data


def _floats(msg: Any) -> tuple[float, ...]:
    return tuple(float(x) for x in msg.data)


def _hall(msg: Any) -> tuple[int, ...]:
    return tuple(int(x) for x in msg.data)


def _joint(msg: Any) -> tuple[float, tuple[float, ...], tuple[float, ...], tuple[float, ...]]:
    stamp = msg.header.stamp
    return ((stamp.sec * 1_000_000_000 + stamp.nanosec) / 1e9, _tuple(msg.position),
            _tuple(msg.velocity), _tuple(msg.effort))


def _tuple(values: Any) -> tuple[float, ...]:
    return tuple(float(x) for x in values)


# topic -> (message type, decoder of its value)
TOPIC_TYPES: dict[str, tuple[type, Callable[[Any], Any] | None]] = {
    "hall": (UInt8MultiArray, _hall), "phase_currents": (Float64MultiArray, _floats),
    "wheel_state": (JointState, _joint), "gates": (Float64MultiArray, None)}


def _topics(role: str, params: Mapping[str, Any]) -> tuple[tuple[str, ...], str | None]:
    """(the tick inputs' topics, the held reference's topic or None) of ``role``."""
    if role == "driver":
        return ("wheel_state",), None
    if role == "current_pi":
        return ("hall", "phase_currents"), params.get("reference_topic") or "current_ref"
    if role == "commutation":
        return ("hall", "duty") + (("phase_currents",) if params.get("overlap") else ()), None
    return tuple(LAW_ROLES[role]["inputs"]), None


def _inputs(role: str, values: dict[str, Any]) -> dict[str, Any]:
    """The law's ``inputs`` of one tick from the decoded messages ``values`` {topic: value}."""
    if role == "driver":
        t, pos, vel, eff = values["wheel_state"]
        return {"time": t, "position": pos, "velocity": vel, "effort": eff}
    if role in ("current_pi", "commutation"):
        bits, code = hall_inputs(values.pop("hall"))
        return {"hall": bits, "hall_code": code, **values}
    return values


class LawNode(Node):
    """The role ``role`` played by an instance of the law class ``cls``, reset with
    ``params`` (:func:`halfev_ros.laws.role_law_params`)."""

    def __init__(self, cls: type, params: Mapping[str, Any], role: str = "speed_pi",
                 **kwargs: Any) -> None:
        super().__init__(role, **kwargs)
        self.role = role
        self.failure: str | None = None
        self.exit_code = 0
        self.done: Future[int] = Future()
        self.ticks = 0
        self.inputs, self.held = _topics(role, params)
        self.ratio = loop_ratio(params) if self.held else 1
        names = self.inputs + ((self.held,) if self.held else ())
        self.queues: dict[str, deque[Any]] = {name: deque() for name in names}
        self.reference = 0.0
        output = str(LAW_ROLES[role]["output"])
        self.out_type = TOPIC_TYPES.get(output, (Float64, None))[0]
        self.pub = self.create_publisher(self.out_type, output, TICK_QOS)
        self.subs = [self.create_subscription(TOPIC_TYPES.get(name, (Float64, _float))[0], name,
                                              self._receiver(name), TICK_QOS)
                     for name in self.queues]
        self.law: Any = None   # the law instance (None: it could not be made)
        try:
            self.law = new_law(cls, params, role)
        except LawError as exc:   # subscribed all the same: the graph starts, then stops
            self.fail(str(exc))

    def fail(self, message: str) -> None:
        """Stop with the law's one line: no further answer, the run ends (exit status 1)."""
        self.get_logger().error(message)
        self.failure, self.exit_code = message, 1
        if not self.done.done():
            self.done.set_result(1)

    def _receiver(self, name: str) -> Callable[[Any], None]:
        queue = self.queues[name]
        decode = TOPIC_TYPES.get(name, (Float64, _float))[1] or _float

        def receive(msg: Any) -> None:
            queue.append(decode(msg))
            if self.law is not None and self.failure is None:
                self._answer()
        return receive

    def _ready(self) -> bool:
        if not all(self.queues[name] for name in self.inputs):
            return False
        return self.held is None or self.ticks % self.ratio != 0 or bool(self.queues[self.held])

    def _answer(self) -> None:
        """Answer every tick whose inputs have all arrived (lockstep: one answer per tick)."""
        while self._ready():
            values = {name: self.queues[name].popleft() for name in self.inputs}
            if self.held is not None:
                if self.ticks % self.ratio == 0:   # the first current tick of a speed period
                    self.reference = self.queues[self.held].popleft()
                values["current_ref"] = self.reference
            try:
                out = self.law.step(_inputs(self.role, values))
            except LawError as exc:
                self.fail(str(exc))
                return
            msg = self.out_type()
            msg.data = out if self.out_type is Float64 else [float(x) for x in out]
            self.pub.publish(msg)
            self.ticks += 1
