# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Stand-in nodes: the graph's messages per tick, with callbacks that compute nothing.

Subscriptions are raw (no deserialization) and every message is serialized once up
front, so a tick costs only the middleware's own work: the limit of any node graph
with this message pattern (``halfev-bench`` section 1). This module imports rclpy:
the benchmark imports it only once the environment is prepared.
"""

import time
from collections.abc import Callable
from typing import Any

import rclpy.task
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import BatteryState, JointState
from std_msgs.msg import Float64, Float64MultiArray, Header, MultiArrayDimension, UInt8MultiArray

from halfev_ros import contract
from halfev_ros.nodes.qos import TICK_QOS

# The bare plant's start-up check period, longest connect wait and longest wait for
# one tick's gates [s].
START_CHECK_PERIOD = 0.02
CONNECT_TIMEOUT = 30.0
STALL_TIMEOUT = 10.0


def _speed_loop_messages(publish_clock: bool) -> list[tuple[str, type, Any]]:
    """[(topic, type, sample message)] the plant publishes on every speed-loop tick."""
    joint = JointState(name=list(contract.WHEEL_NAMES), position=[0.0], velocity=[0.0],
                       effort=[0.0])
    # the plant's forms: drawing 10 A (negative, DISCHARGING), REP-105 frames
    bus = BatteryState(voltage=300.0, current=-10.0, present=True,
                       header=Header(frame_id="base_link"),
                       power_supply_status=BatteryState.POWER_SUPPLY_STATUS_DISCHARGING)
    odom = Odometry(header=Header(frame_id="odom"), child_frame_id="base_link")
    odom.pose.pose.position.x, odom.twist.twist.linear.x = 100.0, 16.7
    state = Float64MultiArray(data=[0.0] * len(contract.PLANT_STATE_LABELS))
    state.layout.dim = [MultiArrayDimension(label=label, size=1, stride=1)
                        for label in contract.PLANT_STATE_LABELS]
    speed: list[tuple[str, type, Any]] = [("wheel_speed", Float64, Float64(data=59.5)),
             ("vehicle_speed", Float64, Float64(data=16.7)),
             ("wheel_state", JointState, joint), ("dc_bus", BatteryState, bus),
             ("odom", Odometry, odom),
             ("plant_state", Float64MultiArray, state)]
    if publish_clock:
        speed.insert(0, ("/clock", Clock, Clock()))
    return speed


class BarePlant(Node):
    """Publishes tick k's sensors, waits for tick k's gates, repeats (the plant's lockstep).

    The measured interval runs from the gates of tick ``warmup`` to the last gates.
    """

    def __init__(self, ratio: int, ticks: int, warmup: int = 0, extra_subscribers: int = 0,
                 settle: float = 0.0, publish_clock: bool = True, **kwargs: Any) -> None:
        super().__init__("plant", **kwargs)
        self.ratio, self.total, self.warmup = ratio, warmup + ticks, warmup
        self.extra, self.settle = extra_subscribers, settle
        self.tick = 0
        self.t_start: float | None = None
        self.t_end: float | None = None
        self.failure: str | None = None
        self.done: rclpy.task.Future = rclpy.task.Future()
        q = TICK_QOS
        speed = _speed_loop_messages(publish_clock)
        self.topics = [name for name, _, _ in speed] + ["hall", "phase_currents"]
        self.speed_out: list[tuple[Any, bytes]] = [
            (self.create_publisher(cls, name, q), serialize_message(msg))
            for name, cls, msg in speed]
        self.p_hall = self.create_publisher(UInt8MultiArray, "hall", q)
        self.p_cur = self.create_publisher(Float64MultiArray, "phase_currents", q)
        self.m_hall = serialize_message(UInt8MultiArray(data=[1, 0, 1]))
        self.m_cur = serialize_message(Float64MultiArray(data=[12.5, -12.5, 0.0]))
        self.create_subscription(Float64MultiArray, "gates", self.on_gates, q, raw=True)
        self._since = time.monotonic()
        self._connected: float | None = None
        self._last_gates: float | None = None
        self._timer = self.create_timer(START_CHECK_PERIOD, self._try_start)

    def _missing(self) -> list[str]:
        # The graph view of this process may be ahead of the writers' matching: require both.
        ns = self.get_namespace().rstrip("/")
        missing = [f"{pub.topic_name} (matched subscribers {pub.get_subscription_count()}/{need})"
                   for pub, need in self._own_needs() if pub.get_subscription_count() < need]
        for name in self.topics + ["speed_ref", "current_ref", "duty", "gates"]:
            full = name if name.startswith("/") else f"{ns}/{name}"
            need = len(contract.CONSUMERS.get(name, ())) + self.extra
            if self.count_publishers(full) < 1 or self.count_subscribers(full) < need:
                missing.append(f"{full} (publishers {self.count_publishers(full)}/1, subscribers "
                               f"{self.count_subscribers(full)}/{need})")
        return missing

    def _own_needs(self) -> list[tuple[Any, int]]:
        pubs = [p for p, _ in self.speed_out] + [self.p_hall, self.p_cur]
        return [(p, len(contract.CONSUMERS.get(name, ())) + self.extra)
                for p, name in zip(pubs, self.topics, strict=False)]

    def _try_start(self) -> None:
        now = time.monotonic()
        if self._last_gates is not None:   # running: watch for a stalled tick
            if now - self._last_gates > STALL_TIMEOUT:
                self._fail(f"bare stand-ins: no gates for tick {self.tick} "
                           f"within {STALL_TIMEOUT:g} s")
            return
        missing = self._missing()
        if missing:
            if now - self._since > CONNECT_TIMEOUT:
                self._fail(f"bare stand-ins did not connect within {CONNECT_TIMEOUT:g} s; "
                           "missing: " + "; ".join(missing))
            return
        self._connected = self._connected or now
        if now - self._connected < self.settle:
            return
        self._last_gates = now
        if self.warmup == 0:
            self.t_start = time.monotonic()
        self.publish_tick()

    def _fail(self, text: str) -> None:
        self.failure = text
        self._timer.cancel()
        if not self.done.done():
            self.done.set_result(False)

    def publish_tick(self) -> None:
        """Publish one current-loop tick's sensors (and the speed loop's on its ticks)."""
        if self.tick % self.ratio == 0:
            for pub, msg in self.speed_out:
                pub.publish(msg)
        self.p_hall.publish(self.m_hall)
        self.p_cur.publish(self.m_cur)

    def on_gates(self, _msg: bytes) -> None:
        self.tick += 1
        if self.tick == self.warmup:
            self.t_start = time.monotonic()
        if self.tick >= self.total:
            self.t_end = time.monotonic()
            self._timer.cancel()
            if not self.done.done():
                self.done.set_result(True)
            return
        self._last_gates = time.monotonic()
        self.publish_tick()

    def ticks_per_s(self) -> float:
        """Measured current-loop ticks per second of wall time (once the run is done)."""
        if self.t_start is None or self.t_end is None:
            raise RuntimeError("bare plant: ticks_per_s before the measured run ended")
        return (self.total - self.warmup) / (self.t_end - self.t_start)

class BareCurrentPI(Node):
    """Answers ``duty`` once it has tick n's hall and phase currents (and current_ref on
    speed ticks)."""

    def __init__(self, ratio: int, **kwargs: Any) -> None:
        super().__init__("current_pi", **kwargs)
        self.ratio = ratio
        self.n_hall = self.n_cur = self.n_ref = self.sent = 0
        self.msg = serialize_message(Float64(data=0.1))
        self.pub = self.create_publisher(Float64, "duty", TICK_QOS)
        self.create_subscription(UInt8MultiArray, "hall", self.on_hall, TICK_QOS, raw=True)
        self.create_subscription(Float64MultiArray, "phase_currents", self.on_cur, TICK_QOS,
                                 raw=True)
        self.create_subscription(Float64, "current_ref", self.on_ref, TICK_QOS, raw=True)

    def on_hall(self, _msg: bytes) -> None:
        self.n_hall += 1
        self.answer()

    def on_cur(self, _msg: bytes) -> None:
        self.n_cur += 1
        self.answer()

    def on_ref(self, _msg: bytes) -> None:
        self.n_ref += 1
        self.answer()

    def answer(self) -> None:
        while self.n_hall > self.sent and self.n_cur > self.sent:
            if self.sent % self.ratio == 0 and self.n_ref <= self.sent // self.ratio:
                return
            self.pub.publish(self.msg)
            self.sent += 1

class BareCommutation(Node):
    """Answers ``gates`` once it has tick n's hall and duty."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("commutation", **kwargs)
        self.n_hall = self.n_duty = self.sent = 0
        self.msg = serialize_message(Float64MultiArray(data=[0.55, 0.0, 0.0, 0.0, 0.45, 0.0]))
        self.pub = self.create_publisher(Float64MultiArray, "gates", TICK_QOS)
        self.create_subscription(UInt8MultiArray, "hall", self.on_hall, TICK_QOS, raw=True)
        self.create_subscription(Float64, "duty", self.on_duty, TICK_QOS, raw=True)

    def on_hall(self, _msg: bytes) -> None:
        self.n_hall += 1
        self.answer()

    def on_duty(self, _msg: bytes) -> None:
        self.n_duty += 1
        self.answer()

    def answer(self) -> None:
        while self.n_hall > self.sent and self.n_duty > self.sent:
            self.pub.publish(self.msg)
            self.sent += 1


class BareSpeedPI(Node):
    """Answers ``current_ref`` once it has tick n's wheel speed and speed reference."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("speed_pi", **kwargs)
        self.n_w = self.n_ref = self.sent = 0
        self.msg = serialize_message(Float64(data=20.0))
        self.pub = self.create_publisher(Float64, "current_ref", TICK_QOS)
        self.create_subscription(Float64, "wheel_speed", self.on_w, TICK_QOS, raw=True)
        self.create_subscription(Float64, "speed_ref", self.on_ref, TICK_QOS, raw=True)
        # the real speed_pi reads vehicle_speed too (vehicle feedback, the feedforward)
        self.create_subscription(Float64, "vehicle_speed", self.on_v, TICK_QOS, raw=True)

    def on_v(self, _msg: bytes) -> None:
        pass

    def on_w(self, _msg: bytes) -> None:
        self.n_w += 1
        self.answer()

    def on_ref(self, _msg: bytes) -> None:
        self.n_ref += 1
        self.answer()

    def answer(self) -> None:
        while self.n_w > self.sent and self.n_ref > self.sent:
            self.pub.publish(self.msg)
            self.sent += 1


class BareDriver(Node):
    """Answers every ``wheel_state`` with a ``speed_ref``."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("driver", **kwargs)
        self.msg = serialize_message(Float64(data=16.7))
        self.pub = self.create_publisher(Float64, "speed_ref", TICK_QOS)
        self.create_subscription(JointState, "wheel_state", self.on_state, TICK_QOS, raw=True)

    def on_state(self, _msg: bytes) -> None:
        self.pub.publish(self.msg)


STANDIN_CLASSES: dict[str, Callable[..., Node]] = {
    "plant": BarePlant, "current_pi": BareCurrentPI, "commutation": BareCommutation,
    "speed_pi": BareSpeedPI, "driver": BareDriver}


def make_standin(name: str, ratio: int, ticks: int = 0, warmup: int = 0,
                 extra_subscribers: int = 0, settle: float = 0.0, **node_kwargs: Any) -> Node:
    """Stand-in ``name``; ``ratio`` current-loop ticks per speed-loop tick, and for the plant
    ``ticks`` measured after ``warmup``, ``settle`` [s] after the graph is connected."""
    if name == "plant":
        return BarePlant(ratio, ticks, warmup, extra_subscribers, settle, **node_kwargs)
    if name == "current_pi":
        return BareCurrentPI(ratio, **node_kwargs)
    return STANDIN_CLASSES[name](**node_kwargs)
