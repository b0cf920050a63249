# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The tick-node base: a controller declares its inputs, its output and its step.

:class:`TickNode` builds, once per configure, what every controller repeats: the guard,
the lockstep pairing, the pinned subscriptions, the output's publisher (held publish),
the activation check and the watchdog. Each input's callback is bound to the lockstep or
the paced path at configure time, so no callback asks for the mode. Lockstep: the n-th
message of each per-tick input forms tick n (:mod:`halfev_ros.nodes.lockstep`); paced:
each input keeps its latest value and the ``trigger`` input runs the step with them.
The watchdog names the first input still missing and its producer from the contract
(:data:`halfev_ros.contract.TOPIC_BY_NAME`). Details: docs/nodes.md.
"""

from collections.abc import Callable, Mapping, Sequence
from typing import Any, NamedTuple

from rclpy.publisher import Publisher
from rclpy.subscription import Subscription

from halfev_ros import contract
from halfev_ros.config.params import loop_ratio, tick_period_ns
from halfev_ros.io.cdr.message import float64_bytes, float64_from_bytes
from halfev_ros.io.cdr.topics import hall_code_from_bytes
from halfev_ros.nodes.backpressure import held_publish
from halfev_ros.nodes.base import HalfevNode
from halfev_ros.nodes.decode import float64_data, uint8_data
from halfev_ros.nodes.guard import InputGuard
from halfev_ros.nodes.lockstep import Lockstep
from halfev_ros.nodes.pinning import ProducerPins
from halfev_ros.nodes.qos import TICK_QOS
from halfev_ros.nodes.ready import OutputsMatched, controller_schema, declare_external_roles

Decode = Callable[[bytes], Any]


class Input(NamedTuple):
    """One tick input of a :class:`TickNode`.

    ``decode(data)`` gives the value of a serialized message (a bad one: the guard's safe
    value, counted). ``every``: 1 for one message per tick; k > 1 (or ``take`` given) for a
    slower topic whose m-th value goes to ``take(value)`` before tick m * k (paced: at once).
    ``trigger``: paced, this input's message runs the step. ``paced``: paced, what a value
    does instead of being kept (the step then gets ``initial``). ``initial``: paced, the
    value before the first message. ``prime``: lockstep, the tick-0 value (no message)."""

    topic: str
    msg_type: type
    decode: Decode
    every: int = 1
    take: Callable[[Any], None] | None = None
    trigger: bool = False
    paced: Callable[[Any], None] | None = None
    initial: Any = None
    prime: Any = None


class TickNode(HalfevNode):
    """Base of the controller nodes: ``tick_inputs()``, ``output`` and ``step(*values)``.

    ``step`` gets tick n's values of the per-tick inputs in their declared order and
    publishes with :attr:`publish`. Subclasses build their law in :meth:`configure_law`
    and compile it in :meth:`warm_up` (called after configure)."""

    output: tuple[str, type] = ("", object)   # (topic, message type) of the one output
    # the serialized safe output every inactive tick answers (default: a current of 0 A)
    safe_bytes = float64_bytes(0.0)

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        cls.schema_name = cls.node_name   # a controller's parameters: its config section

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(self.node_name, controller_schema(), **kwargs)
        self.external_roles = declare_external_roles(self)   # readers at activation

    # ---- what a controller gives -----------------------------------------------------
    def configure_law(self, values: Mapping[str, Any]) -> None:
        """Build the law's objects from the parameter values (raise ConfigError to refuse)."""

    def tick_inputs(self) -> Sequence[Input]:
        """The node's inputs under its parameters (after :meth:`configure_law`)."""
        raise NotImplementedError

    def step(self, *values: Any) -> None:
        """One tick of the law on tick n's input values; publishes the answer."""
        raise NotImplementedError

    def stepper(self) -> Callable[..., None]:
        """The step of this run's law (default :meth:`step`)."""
        return self.step

    def ready_settings(self) -> dict[str, bool] | None:
        """The run's input-selecting settings the node knows (for its readers' count)."""
        return None

    def make_ready(self, publisher: Publisher, subscriptions: Mapping[str, Subscription],
                   ) -> OutputsMatched:
        """The activation check: the output matched to its readers."""
        return OutputsMatched(self, {self.output[0]: publisher},
                              self.values["extra_subscribers"], settings=self.ready_settings())

    # ---- built once ------------------------------------------------------------------
    def configure(self) -> None:
        v = self.values
        self.lockstep = v["mode"] == "lockstep"
        self.guard = InputGuard(self)   # the inputs' decoders apply its safe values
        self.configure_law(v)
        inputs = tuple(self.tick_inputs())
        per_tick = [i for i in inputs if i.every == 1 and i.take is None]
        held = [(i.topic, i.every, i.take or _no_take) for i in inputs if i not in per_tick]
        step = self.stepper()
        self.ticks = Lockstep(step, [i.topic for i in per_tick], held=held[0] if held else None)
        for i in per_tick:
            if i.prime is not None:
                self.ticks.prime(i.topic, i.prime)
        # the watchdog names first the plant's topics and the answers to the tick before
        # (primed): the tick begins with them; then the answers to this tick
        oldest_first = sorted(inputs, key=lambda i: (
            contract.TOPIC_BY_NAME[i.topic].source != "plant", i.prime is None))
        self.missing_order = tuple(i.topic for i in oldest_first)
        topic, msg_type = self.output
        self.pub: Publisher = self.create_publisher(msg_type, topic, TICK_QOS)
        self.publish = held_publish(self, self.pub, topic)
        self.pins = ProducerPins(self, self.lockstep, self.guard)
        callbacks = self._lockstep_callbacks(inputs) if self.lockstep else \
            self._paced_callbacks(inputs, per_tick, step)
        self.input_subscriptions = {
            i.topic: self.pins.subscribe(i.msg_type, i.topic, callbacks[i.topic])
            for i in inputs}
        self.ready = self.make_ready(self.pub, self.input_subscriptions)
        if self.lockstep:
            self.guard.watch(self.ticks, self._missing, v["input_timeout"])

    def _lockstep_callbacks(self, inputs: Sequence[Input]) -> dict[str, Decode]:
        return {i.topic: self.ticks.input(i.topic, i.decode) for i in inputs}

    def _paced_callbacks(self, inputs: Sequence[Input], per_tick: Sequence[Input],
                         step: Callable[..., None]) -> dict[str, Decode]:
        latest = self._latest = [i.initial for i in per_tick]
        self._latest_index = {i.topic: k for k, i in enumerate(per_tick)}
        out = {}
        for i in inputs:
            out[i.topic] = _paced(i, per_tick.index(i) if i in per_tick else -1, latest, step)
        return out

    def answer_safe(self) -> None:
        """An inactive tick: the safe output, counted (``inactive_ticks``)."""
        self.inactive_ticks += 1
        self.publish(self.safe_bytes)

    def latest(self, topic: str) -> Any:
        """Paced: the value of ``topic`` the next step takes (its latest message's)."""
        return self._latest[self._latest_index[topic]]

    def activate(self) -> None:
        self.ready.wait(self.values["activate_timeout"])
        if self.activations:
            self.reactivate()

    def reactivate(self) -> None:
        """Activated again: start bumpless from the safe output (reset what integrates)."""

    def on_values_changed(self, values: Mapping[str, Any]) -> None:
        self.pins.update_validity()
        self.retune(values)

    def retune(self, values: Mapping[str, Any]) -> None:
        """Apply accepted run-time parameter changes to the law."""

    @property
    def tick(self) -> int:
        """Lockstep ticks answered so far."""
        return self.ticks.tick

    def _missing(self) -> tuple[str, str]:
        """The first input of the waiting tick without a value, and its producer."""
        for topic in self.missing_order:
            if not self.ticks.ready(topic):
                return topic, contract.TOPIC_BY_NAME[topic].source
        topic = self.missing_order[-1]
        return topic, contract.TOPIC_BY_NAME[topic].source


def _no_take(value: Any) -> None:
    """A slower input whose value the step does not read (its tick waits for it all the
    same)."""


def _paced(i: Input, k: int, latest: list[Any], step: Callable[..., None]) -> Decode:
    """The paced callback of input ``i`` (``k``: its place among the step's values)."""
    decode = i.decode
    if k < 0 or i.paced is not None:
        act = (i.take or _no_take) if k < 0 else (i.paced or _no_take)

        def handle(data: bytes) -> None:
            act(decode(data))
    elif i.trigger:
        def handle(data: bytes) -> None:
            latest[k] = decode(data)
            step(*latest)
    else:
        def handle(data: bytes) -> None:
            latest[k] = decode(data)
    return handle


def speed_loop_period(values: Mapping[str, Any]) -> float:
    """The speed loop's sample period [s] under the parameter ``values``."""
    return loop_ratio(values) * tick_period_ns(values) / 1e9


# ---- decoders of the tick topics: one lookup or unpack, anything else through the guard,
# which applies the safe value and counts the rejection
def hall_decoder(guard: InputGuard) -> Decode:
    """The packed Hall code of a ``hall`` message (malformed: 0, all switches off)."""
    def decode(data: bytes) -> int:
        code = hall_code_from_bytes(data)
        return guard.hall_code(uint8_data(data)) if code is None else code
    return decode


def scalar_decoder(guard: InputGuard, topic: str, safe: float = 0.0) -> Decode:
    """The finite value of a ``std_msgs/Float64`` message of ``topic`` (else ``safe``)."""
    def decode(data: bytes) -> float:
        x = float64_from_bytes(data)
        if x is not None and x * 0.0 == 0.0:   # finite (NaN and inf give NaN)
            return x
        return guard.scalar(float64_data(data) if x is None else x, topic, safe)
    return decode
