# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Each tick subscription knows its producer: publisher pinning and sequence checks.

Every tick topic has one producer (:mod:`halfev_ros.contract`). The first
publisher a subscription hears from is pinned, unless the graph shows another
publisher on the topic that carries the producer's node name and namespace and
this one does not (a foreign node in the same domain and namespace). From then
on a message whose ``publisher_gid`` is not the pinned one is rejected before
it reaches the node: counted per topic on ``diagnostics`` (``foreign``), named
once in the log, and it never occupies a tick. The pinned producer's
``publication_sequence_number`` must grow by one per message: in lockstep a
gap is a lost message and stops the run naming topic and producer; in paced
mode it is counted (``lost``).

Details: docs/nodes.md.
"""

import inspect
import time
from collections import deque
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

from rclpy.node import Node
from rclpy.subscription import Subscription

from halfev_ros import contract
from halfev_ros.nodes.backpressure import output_timeout_spec
from halfev_ros.nodes.base import HalfevNode
from halfev_ros.nodes.guard import InputGuard
from halfev_ros.nodes.qos import TICK_QOS

if TYPE_CHECKING:
    from halfev_ros.config.params import Spec

Handle = Callable[[Any], None]


class Report(Protocol):
    """Where dropped messages are counted and faults told (a node's guard)."""

    def count(self, kind: str, topic: str, n: int = 1) -> None: ...

    def fault(self, text: str) -> None: ...


@runtime_checkable
class Ticking(Protocol):
    """A node that counts its ticks (named when a message is lost)."""

    @property
    def tick(self) -> int: ...

# rclpy looks at the callback's signature to decide whether it takes the MessageInfo
_WITH_INFO = inspect.Signature([
    inspect.Parameter("data", inspect.Parameter.POSITIONAL_ONLY),
    inspect.Parameter("info", inspect.Parameter.POSITIONAL_ONLY)])
UNKNOWN = "an unknown node"
_NEVER = object()   # a pin no gid equals: every message takes the checked path
VALIDITY_PERIODS = 2.0   # a tick input is valid for two periods of its loop (paced mode)


def tick_io_schema() -> dict[str, "Spec"]:
    """The parameters of every node with tick inputs and outputs: the pace and an input's
    validity (paced mode), the longest wait for a stalled reader."""
    from halfev_ros.config.params import Spec
    return {
        "output_timeout": output_timeout_spec(),
        "rate": Spec(float, 1.0, "", "Paced mode: sim seconds per wall second (the wall time "
                     "of a period)", positive=True, max=1000.0),
        "input_validity": Spec(float, VALIDITY_PERIODS, "periods", "Paced mode: a tick input "
                               "older than this many periods of its loop (wall time from its "
                               "source timestamp) is dropped, never applied late",
                               min=0.1, max=1e6),
    }


def paced_validity(node: HalfevNode) -> Callable[[str], float]:
    """``validity(topic)`` [s] of wall time under the parameter values of the paced ``node``."""
    def validity(topic: str) -> float:
        values = node.values
        loop_rate = values[contract.TICK_LOOP[topic] + "_loop_rate"]
        return values["input_validity"] / (loop_rate * values["rate"])
    return validity


def gid_hex(gid: Any) -> str:
    """The hex form of a publisher gid (any bytes-like)."""
    return bytes(gid).hex()


class ProducerPins:
    """The pinned producers of one node's tick subscriptions.

    :param node: the subscribing node (a :class:`halfev_ros.nodes.base.HalfevNode` for
        lockstep and the paced validity).
    :param lockstep: a sequence gap stops the run; otherwise (paced) it is counted as lost
        and a message older than its validity (:func:`paced_validity`) is dropped.
    :param report: where drops are counted and faults told (``count(kind, topic, n)``,
        ``fault(text)``): the node's guard, which then names and reports the producers.
    :param validity: False: no age limit in paced mode either (e.g. a recorder).
    """

    def __init__(self, node: Node, lockstep: bool, report: Report, validity: bool = True,
                 ) -> None:
        self.node = node
        self.lockstep = lockstep
        self.validity = (paced_validity(node) if validity and not lockstep
                         and isinstance(node, HalfevNode) else None)
        self.max_age_ns: dict[str, int] = {}  # topic -> ns, paced mode only
        self.pinned: dict[str, tuple[bytes, str]] = {}   # topic -> (gid, producer name)
        self.first_seq: dict[str, int] = {}   # topic -> sequence number of the first message
        self.foreign: dict[str, dict[bytes, str]] = {}   # topic -> {gid: publisher name}
        # topic -> want_stamps(fn): its messages' source times to fn
        self._stampers: dict[str, Callable[[Callable[[Any], None]], int]] = {}
        self.report = report
        if isinstance(report, InputGuard):
            report.attach_pins(self)

    def subscribe(self, msg_type: type, topic: str, handle: Handle) -> Subscription:
        """Subscribe ``handle(data)`` to the tick topic ``topic`` through its pinned producer."""
        producer = contract.TOPIC_BY_NAME[topic].source
        self.update_validity()
        return self.node.create_subscription(msg_type, topic,
                                             self.callback(topic, producer, handle),
                                             TICK_QOS, raw=True)

    def update_validity(self) -> None:
        """Re-read the validity of every topic (paced mode: the rate may change at run time)."""
        if self.validity is None:
            return
        for topic in contract.TICK_LOOP:
            self.max_age_ns[topic] = int(self.validity(topic) * 1e9)

    def callback(self, topic: str, producer: str, handle: Handle) -> Callable[..., None]:
        """The subscription callback of ``topic`` (its producer: the node name ``producer``)
        that hands the bytes of the pinned producer's messages to ``handle(data)``."""
        pin: object = None
        real: object = None   # the pinned producer's gid (``pin`` is _NEVER on the checked path)
        expected = 0
        pins = self
        max_age = self.max_age_ns if self.validity is not None else None
        time_ns = time.time_ns
        checked: Callable[[Any], bool] | None = None   # a user's producer: False: drop it
        # stamp(info): the source times of this topic, for a check elsewhere
        stamp: Callable[[Any], None] | None = None

        def callback(*args: Any) -> None:
            nonlocal pin, real, expected, checked
            data, info = args[0] if len(args) == 1 else args
            gid = info["publisher_gid"]["data"]
            seq = info["publication_sequence_number"]
            # the checked path (a user's producer, or source times wanted) takes this rare
            # branch on every message; our own producers keep the plain path
            slow = gid != pin
            if slow and (real is None or gid != real):
                if pin is not None or not pins._admit(topic, producer, gid):
                    pins._reject(topic, gid)
                    return
                pin = real = gid
                expected = seq
                pins.first_seq[topic] = seq
                checked = pins._conformance(topic, producer)
                if checked is None and stamp is None:
                    slow = False
                else:
                    pin = _NEVER
            if seq != expected and not pins._gap(topic, expected, seq):
                if seq > expected:
                    expected = seq + 1   # counted once: go on from here
                return
            expected = seq + 1
            if max_age is not None and time_ns() - info["source_timestamp"] > max_age[topic]:
                pins.report.count("stale", topic)
                return
            if slow:
                if stamp is not None:
                    stamp(info)
                if checked is not None and not checked(info):
                    return
            handle(data)

        def want_stamps(fn: Callable[[Any], None]) -> int:
            """From now on ``fn(info)`` for every taken message (the checked path); returns
            the messages taken before."""
            nonlocal stamp, pin
            stamp = fn
            if real is None:
                return 0
            pin = _NEVER
            return expected - pins.first_seq[topic]
        self._stampers[topic] = want_stamps
        callback.__signature__ = _WITH_INFO  # type: ignore[attr-defined]  # read by rclpy
        return callback

    # ---- the rare paths ----------------------------------------------------------------
    def _conformance(self, topic: str, producer: str) -> Callable[[Any], bool] | None:
        """The check of each message of ``topic`` when its pinned producer is not ours (a
        node of the user's in the producer's role), or None (ours: no cost on the hot path).

        Lockstep allows the role one answer per tick of its loop. Message ``n`` (counted
        from 1: tick n - 1's answer) is a second answer in one tick when

        - it is beyond the node's ``answers_allowed(topic)`` (the ticks begun so far); or
        - it was sent (its DDS source timestamp) before the n-th message of
          ``answer_floor(topic)``, an input of the producer's tick n - 1 that this node
          reads too (e.g. the commutation node: ``hall`` for a user's current_pi): no answer
          to tick n - 1 can be older than its input; or
        - (without such an input) it was sent before this node's own message that lets the
          producer's tick n - 1 begin (``answer_output(topic)``: the name of the method that
          sends it, e.g. the plant's tick).

        The time rules read one clock, the host's (the graph on one machine, as LOCALHOST
        discovery keeps it). A driver that plays a fixed sequence (a replay, no
        ``wheel_state`` subscription) may publish ahead and is not checked."""
        node = self.node
        allowed = getattr(node, "answers_allowed", None)
        name = self.pinned.get(topic, (None, UNKNOWN))[1]
        own = f"{node.get_namespace().rstrip('/')}/{producer}"
        if not self.lockstep or not isinstance(node, HalfevNode) or allowed is None or \
                name == own or allowed(topic) is None:
            return None
        role_name = contract.producer_role(topic)
        if role_name is None:   # not a role's output: nothing to answer for
            return None
        role = contract.ROLES[role_name]
        if role.name == "driver" and not self._subscribes(name, "wheel_state"):
            return None
        where = self._full_name(topic)

        def fail(n, why, tick):
            if node.finished:
                return
            node.fail(f"conformance: {name} answered twice in {role.loop}-loop tick {tick} on "
                      f"{where} (message {n}, {why}); the {role.name} role expects "
                      f"{role.answers}")

        floor = self._floor(topic, fail)
        sent = None if floor is not None else self._stamp_answers(topic)
        count = 0

        def check(info):
            nonlocal count
            count += 1
            if node.finished:
                return False
            limit = allowed(topic)
            if count > limit:
                fail(count, f"{limit} ticks begun", limit - 1)
                return False
            if floor is not None:
                return floor(count, info["source_timestamp"])
            if sent is not None and count == limit and count > 1 and \
                    info["source_timestamp"] < sent[0]:
                fail(count, f"sent before tick {count - 1} could begin", count - 2)
                return False
            return True
        return check

    def _floor(self, topic: str, fail: Callable[[int, str, int], None],
               ) -> Callable[[int, int], bool] | None:
        """``floor(n, sent_ns)`` -> False when message ``n`` of ``topic`` was sent before the
        n-th message of the node's ``answer_floor(topic)`` (checked at once, or when that
        message comes); None when the node names no such input."""
        choose = getattr(self.node, "answer_floor", None)
        source = choose(topic) if choose is not None else None
        if source is None or source not in self._stampers:
            return None
        # source times [ns] of the input's messages not compared yet
        inputs: deque[int | None] = deque()
        # (n, sent ns) of answers whose input has not come yet
        pending: deque[tuple[int, int]] = deque()

        def compare(n, sent_ns, input_ns):
            if n > 1 and input_ns is not None and sent_ns < input_ns:
                fail(n, f"sent before the input of tick {n - 1} ({self._full_name(source)} "
                        f"message {n})", n - 2)
                return False
            return True

        def on_input(info):
            inputs.append(info["source_timestamp"])
            while pending and inputs:
                n, sent_ns = pending.popleft()
                compare(n, sent_ns, inputs.popleft())

        def floor(n, sent_ns):
            if inputs and not pending:
                return compare(n, sent_ns, inputs.popleft())
            pending.append((n, sent_ns))
            return True   # compared when the input comes (the run stops then if need be)
        # the input's messages taken before now: their times are unknown (not compared)
        inputs.extend([None] * self._stampers[source](on_input))
        return floor

    def _stamp_answers(self, topic: str) -> list[int] | None:
        """[wall time ns] of the node's latest message that lets the producer of ``topic``
        begin its next tick, kept up to date from now on; None when the node names none."""
        output = getattr(self.node, "answer_output", None)
        method = output(topic) if output is not None else None
        if method is None:
            return None
        sent = [0]
        inner = getattr(self.node, method)
        time_ns = time.time_ns

        def stamped(*args: Any, **kwargs: Any) -> Any:
            sent[0] = time_ns()   # before the message goes out: no answer to it is older
            return inner(*args, **kwargs)
        setattr(self.node, method, stamped)
        return sent

    def _subscribes(self, name: str, topic: str) -> bool:
        """Does the node ``name`` (fully qualified) subscribe ``topic`` (graph view now)?"""
        return any(f"{ep.node_namespace.rstrip('/')}/{ep.node_name}" == name
                   for ep in self.node.get_subscriptions_info_by_topic(self._full_name(topic)))

    def _full_name(self, topic: str) -> str:
        return self.node.resolve_topic_name(topic)

    def publishers_of(self, topic: str) -> dict[bytes, str]:
        """{gid bytes: "namespace/name"} of the topic's publishers in the graph now."""
        out = {}
        for ep in self.node.get_publishers_info_by_topic(self._full_name(topic)):
            if "_NODE_NAME_UNKNOWN_" in ep.node_name:
                continue   # its node's name has not reached us yet: looked up again later
            ns = ep.node_namespace.rstrip("/")
            out[bytes(ep.endpoint_gid)] = f"{ns}/{ep.node_name}"
        return out

    def _admit(self, topic: str, producer: str, gid: Any) -> bool:
        """Pin ``gid`` as the producer of ``topic``? (Its first message.)"""
        if gid in self.foreign.get(topic, ()):
            return False
        pubs = self.publishers_of(topic)
        own_ns = self.node.get_namespace().rstrip("/")
        expected = f"{own_ns}/{producer}"
        name = pubs.get(bytes(gid), UNKNOWN)
        if topic.startswith("/"):
            # an absolute topic (/clock) has one producer for all vehicles: a plant in
            # any namespace (the first vehicle's); another publisher is foreign while one is
            if not name.endswith("/" + producer) and \
                    any(n.endswith("/" + producer) for n in pubs.values()):
                return False
        elif name != expected and expected in pubs.values():
            return False   # the named producer is there: this one is someone else
        self.pinned[topic] = (gid, name)
        self.node.get_logger().debug(f"'{topic}': pinned to the publisher of {name} "
                                    f"(gid {gid_hex(gid)})")
        return True

    def _reject(self, topic: str, gid: Any) -> None:
        known = self.foreign.setdefault(topic, {})
        if gid not in known:
            name = self.publishers_of(topic).get(bytes(gid), UNKNOWN)
            known[gid] = name
            pinned = self.pinned.get(topic, (None, "?"))[1]
            self.report.fault(f"'{topic}': rejecting messages from a second publisher, "
                                  f"{name} (gid {gid_hex(gid)}); the producer is {pinned}")
        self.report.count("foreign", topic)

    def _gap(self, topic: str, expected: int, seq: int) -> bool:
        """A gap (or repeat) in the producer's sequence numbers; True to take the message."""
        name = self.pinned[topic][1]
        if seq < expected:
            self.report.count("repeated", topic)
            return False
        lost = seq - expected
        self.report.count("lost", topic, lost)
        node = self.node
        if self.lockstep and isinstance(node, HalfevNode):
            if node.finished:
                return False   # the run has stopped already
            tick = node.tick if isinstance(node, Ticking) else "?"
            node.fail(f"lockstep: {lost} '{topic}' message(s) from {name} lost before "
                           f"tick {tick} (sequence number {seq}, expected {expected})")
            return False
        return True

    def foreign_names(self, topic: str) -> list[str]:
        """The foreign publishers of ``topic`` seen so far; names that had not reached this
        node when their first message came are looked up again."""
        known = self.foreign.get(topic, {})
        if UNKNOWN in known.values():
            pubs = self.publishers_of(topic)
            for gid, name in known.items():
                if name == UNKNOWN:
                    known[gid] = pubs.get(bytes(gid), UNKNOWN)
        return sorted(set(known.values()))

    def diagnostics(self) -> dict[str, Any]:
        """The producers and foreign publishers per topic (for ``diagnostics``)."""
        out: dict[str, Any] = {"producers": {t: name for t, (_, name) in self.pinned.items()}}
        foreign = {t: self.foreign_names(t) for t in self.foreign}
        if foreign:
            out["foreign_publishers"] = foreign
        return out


# The node names of the graph (contract producers, the recorder): the only publishers whose
# /parameter_events and /diagnostics the graph's readers take.
GRAPH_NODE_NAMES = ("plant", "driver", "speed_pi", "traction", "current_pi", "commutation",
                    "recorder")
# The helper nodes of the package's own tools (launcher, bring-up, progress, checks, replay): their
# parameter events speak for themselves and hold nothing of the run, so they are passed over
# (not recorded, not counted as foreign).
TOOL_NODE_NAMES = ("halfev_launch_monitor", "halfev_launch_lifecycle", "launch_progress",
                   "halfev_launch_external", "halfev_check", "halfev_ctl", "soak_monitor",
                   "replay")
# How long [s] a message of a publisher whose node name has not reached this reader is held
# before it counts as foreign (node names travel apart from the data, a little later).
HOLD_TIME = 5.0
HOLD_MAX = 200   # messages held at most (a flood of unnamed publishers is foreign at once)


class OwnNodes:
    """Messages of a topic every node publishes on (``/parameter_events``,
    ``/diagnostics``) taken only from this graph's own nodes: the publisher (its gid, looked
    up once in the ROS graph) must be the node the message speaks of (``claims(data)`` ->
    the fully qualified node names it is about, None if unreadable), and that node one of
    :data:`GRAPH_NODE_NAMES`. A foreign message (another node, or one that speaks for
    another node) is counted as ``foreign`` on ``report`` and named once; a message of a
    publisher whose name has not arrived yet is held until it does (at most
    :data:`HOLD_TIME`), then decided. A message that speaks only for another vehicle's node
    (``skip``) or a tool's helper (:data:`TOOL_NODE_NAMES`) is passed over on its claim.

    :param node: the reading rclpy node (its graph queries); :param topic: resolved name;
    :param report: ``count(kind, topic, n)`` and ``fault(text)``;
    :param handle: ``handle(data, stamp)`` for an own message (``stamp``: what
        ``stamp()`` gave when it arrived);
    :param skip: ``skip(claimed)`` True: a message of another vehicle's node, passed over
        (``handle`` not called, nothing counted as foreign); None: no such rule.
    """

    def __init__(self, node: Node, topic: str, report: Report,
                 claims: Callable[[Any], list[str] | None], handle: Callable[[Any, Any], None],
                 stamp: Callable[[], Any] = lambda: None,
                 skip: Callable[[str], bool] | None = None) -> None:
        self.node, self.topic, self.report = node, topic, report
        self.claims, self.handle, self.stamp, self.skip = claims, handle, stamp, skip
        self.names: dict[bytes, str] = {}   # gid -> fully qualified node name of the publisher
        self.held: list[tuple[float, bytes, Any, Any]] = []   # (time, gid, data, stamp)
        self.named: set[bytes] = set()      # foreign publishers named in the log already
        self.foreign = 0
        self.skipped = 0      # messages of other vehicles' nodes passed over

        def callback(*args: Any) -> None:
            data, info = args[0] if len(args) == 1 else args
            gid = bytes(info["publisher_gid"]["data"])
            if self.held:
                self.service()
            self._decide(gid, data, self.stamp(), time.monotonic())
        callback.__signature__ = _WITH_INFO  # type: ignore[attr-defined]  # read by rclpy
        self.callback = callback   # the subscription callback (raw, with the MessageInfo)

    def _name(self, gid: bytes) -> str | None:
        name = self.names.get(gid)
        if name is None:
            for ep in self.node.get_publishers_info_by_topic(self.topic):
                if "_NODE_NAME_UNKNOWN_" in ep.node_name:
                    continue
                ns = ep.node_namespace.rstrip("/")
                self.names[bytes(ep.endpoint_gid)] = f"{ns}/{ep.node_name}"
            name = self.names.get(gid)
        return name

    def _passed_over(self, claimed: str) -> bool:
        """True for a message about another vehicle's node (its own reader takes it) or a
        helper of the package's tools: not recorded, whoever sent it, so the claim alone
        decides it (a short-lived tool may leave the graph before its name reaches us)."""
        return ((self.skip is not None and self.skip(claimed))
                or claimed.rsplit("/", 1)[-1] in TOOL_NODE_NAMES)

    def _decide(self, gid: bytes, data: Any, stamp: Any, since: float) -> None:
        claimed = self.claims(data)
        if claimed and all(self._passed_over(c) for c in claimed):
            self.skipped += 1
            return
        name = self._name(gid)
        if name is None:
            if len(self.held) < HOLD_MAX and time.monotonic() - since < HOLD_TIME:
                self.held.append((since, gid, data, stamp))
                return
            self._foreign(gid, "an unknown node", "its node never appeared in the graph")
            return
        if not claimed or any(c != name for c in claimed):
            self._foreign(gid, name, f"it speaks for {', '.join(claimed or ['nobody'])}")
            return
        if name.rsplit("/", 1)[-1] not in GRAPH_NODE_NAMES:
            self._foreign(gid, name, "not a node of this graph")
            return
        self.handle(data, stamp)

    def service(self) -> None:
        """Decide the held messages whose publisher's name has arrived (or is overdue)."""
        held, self.held = self.held, []
        for since, gid, data, stamp in held:
            self._decide(gid, data, stamp, since)

    def _foreign(self, gid: bytes, name: str, why: str) -> None:
        self.foreign += 1
        if gid not in self.named:
            self.named.add(gid)
            self.report.fault(f"'{self.topic}': not taking the messages of {name} "
                              f"(gid {gid_hex(gid)}): {why}")
        self.report.count("foreign", self.topic)


def parameter_event_claims(data: Any) -> list[str] | None:
    """[node] a serialized rcl_interfaces/msg/ParameterEvent speaks for; None if unreadable."""
    from rcl_interfaces.msg import ParameterEvent
    from rclpy.serialization import deserialize_message
    try:
        return [deserialize_message(bytes(data), ParameterEvent).node]
    except Exception:  # noqa: BLE001 - malformed: foreign
        return None


def diagnostics_claims(data: Any) -> list[str] | None:
    """The nodes (fully qualified) the statuses of a serialized DiagnosticArray speak for;
    None if unreadable or a status is not one of this package's (``halfev/...``)."""
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.serialization import deserialize_message

    from halfev_ros.io import diagnostics as D
    try:
        msg = deserialize_message(bytes(data), DiagnosticArray)
    except Exception:  # noqa: BLE001
        return None
    nodes = [D.node_of(st.name) for st in msg.status]
    named = [n for n in nodes if n is not None]
    return named if named and len(named) == len(nodes) else None
