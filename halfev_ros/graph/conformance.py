# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""``halfev-launch --external ROLE --check``: a user's node alone against its role's contract.

No plant and no other node: this tool publishes the role's inputs itself, tick by
tick (a short scripted run, :data:`CHECK_TICKS` ticks of the role's loop), waits
for each tick's answer up to the role's ``input_timeout`` and counts the answers
that come before the next tick. The report gives the inputs the node subscribes
(with their QoS), its outputs, the answers per tick and the answer latency
(median and max, wall time from the tick's last input to the answer). Exit
status 0 when the node conforms (one answer per tick, reliable, the contract's
types), 1 otherwise, 2 for bad options. A managed node is configured and
activated first. rclpy is imported inside the functions.
"""

import statistics
import sys
import time
from collections.abc import Mapping
from typing import IO, Any

from halfev_ros import contract
from halfev_ros.errors import UserError
from halfev_ros.graph.external import ExternalNodes, full_name, settings_of
from halfev_ros.graph.lifecycle import LifecycleManager

CHECK_TICKS = 200
SETTLE = 0.005   # s: after a tick's first answer, the time a second answer gets to show
HALL_CYCLE = ((1, 0, 1), (1, 0, 0), (1, 1, 0), (0, 1, 0), (0, 1, 1), (0, 0, 1))


def scripted_input(topic: str, n: int, ratio: int, dt: float) -> Any:   # a message or None
    """The message of ``topic`` for tick ``n`` of the scripted run (None: no message this
    tick; the speed loop's reference reaches a current-loop role every ``ratio`` ticks)."""
    from builtin_interfaces.msg import Time
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64, Float64MultiArray, UInt8MultiArray
    t = n * dt
    if topic == "hall":
        return UInt8MultiArray(data=list(HALL_CYCLE[(n // 5) % 6]))
    if topic == "phase_currents":
        return Float64MultiArray(data=[5.0, -5.0, 0.0])
    if topic == "duty":
        return Float64(data=0.2)
    if topic == "wheel_state":
        msg = JointState(name=list(contract.WHEEL_NAMES), position=[0.0], velocity=[0.0],
                         effort=[0.0])
        msg.header.stamp = Time(sec=int(t), nanosec=int(round((t % 1.0) * 1e9)))
        return msg
    if topic in ("current_ref", "traction_ref"):
        return Float64(data=10.0) if n % ratio == 0 else None
    if topic == "speed_ref":
        return Float64(data=1.0)
    if topic == "vehicle_speed":
        return Float64(data=min(t, 1.0))
    if topic == "wheel_speed":
        return Float64(data=min(t, 1.0) / 0.28)
    raise KeyError(topic)


def _qos_text(ep):
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy
    rel = {ReliabilityPolicy.RELIABLE: "reliable",
           ReliabilityPolicy.BEST_EFFORT: "best-effort"}.get(ep.qos_profile.reliability, "?")
    dur = {DurabilityPolicy.VOLATILE: "volatile",
           DurabilityPolicy.TRANSIENT_LOCAL: "transient-local"}.get(
               ep.qos_profile.durability, "?")
    return f"{ep.topic_type}, {rel}, {dur}"


class Check:
    """The scripted run against the user's node of ``role`` in vehicle ``(ns, params)``."""

    def __init__(self, vehicle: tuple[str, Mapping[str, Mapping[str, Any]]], role: str,
                 timeout: float) -> None:
        self.ns, self.params = vehicle
        self.role = role
        self.timeout = timeout
        self.settings = settings_of(self.params)
        plant = self.params["plant"]
        self.ratio = int(round(plant["current_loop_rate"] / plant["speed_loop_rate"]))
        loop = contract.ROLES[role].loop
        self.dt = 1.0 / plant[f"{loop}_loop_rate"]
        self.ratio_here = self.ratio if loop == "current" else 1
        section = self.params.get(role, {})
        self.input_timeout = float(section.get("input_timeout", 10.0))
        self.inputs = [t for t in contract.ROLES[role].inputs
                       if t in contract.needed_inputs(role, self.settings)]
        self.outputs = contract.ROLES[role].outputs

    def run(self, out: IO[str]) -> int:
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions

        from halfev_ros.nodes.qos import TICK_QOS
        context = Context()
        rclpy.init(args=[], context=context, signal_handler_options=SignalHandlerOptions.NO)
        node = rclpy.create_node("halfev_check", namespace=self.ns, context=context,
                                 start_parameter_services=False)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        arrivals = []
        try:
            pubs: dict[str, Any] = {
                t: node.create_publisher(contract.msg_class(contract.TOPIC_BY_NAME[t].type),
                                         t, TICK_QOS) for t in self.inputs}
            for topic in self.outputs:
                node.create_subscription(contract.msg_class(contract.TOPIC_BY_NAME[topic].type),
                                         topic, lambda _m: arrivals.append(time.monotonic()),
                                         TICK_QOS)
            external = ExternalNodes([(self.ns, self.params)], self.timeout, out=out)
            external.wait()
            fqn = external.found[(self.ns, self.role)]
            self._activate(external.managed)
            self._wait_matched(pubs, executor)
            report = self._complete_view(node, fqn, executor)
            counts, latencies = self._ticks(pubs, arrivals, executor)
        finally:
            executor.remove_node(node)
            executor.shutdown(timeout_sec=1.0)
            node.destroy_node()
            rclpy.try_shutdown(context=context)
        return self._report(fqn, report, counts, latencies, out)

    def _activate(self, managed):
        if not managed:
            return
        manager = LifecycleManager(list(managed))
        try:
            manager.wait_for_services()
            for fqn in managed:
                manager.transition(fqn, "activate", self.timeout)
        finally:
            manager.close()

    def _wait_matched(self, pubs, executor):
        """Every input publisher matched to the node's reader before the first tick."""
        end = time.monotonic() + self.timeout
        while any(p.get_subscription_count() < 1 for p in pubs.values()):
            if time.monotonic() > end:
                raise UserError("--check: the node's readers of "
                                + ", ".join(t for t, p in pubs.items()
                                            if p.get_subscription_count() < 1)
                                + f" did not match within {self.timeout:g} s")
            executor.spin_once(timeout_sec=0.01)

    def _complete_view(self, node, fqn, executor):
        """The node's graph view once this tool's own node has discovered every endpoint the
        launcher saw (discovery reaches each participant apart, endpoint by endpoint); what
        is still missing after ``timeout`` is reported as missing."""
        needed = contract.needed_inputs(self.role, self.settings, external=True)
        end = time.monotonic() + self.timeout
        while True:
            view = self._graph_view(node, fqn)
            if (all(view["subscribes"][t] is not None for t in needed)
                    and all(q is not None for q in view["publishes"].values())) \
                    or time.monotonic() > end:
                return view
            executor.spin_once(timeout_sec=0.05)

    def _graph_view(self, node, fqn):
        """{topic: QoS text} of the node's subscriptions and publications on the role's
        topics ('-' for none)."""
        view: dict[str, dict[str, str | None]] = {"subscribes": {}, "publishes": {}}
        for topic in contract.ROLES[self.role].inputs:
            eps = [ep for ep in node.get_subscriptions_info_by_topic(full_name(self.ns, topic))
                   if f"{ep.node_namespace.rstrip('/')}/{ep.node_name}" == fqn]
            view["subscribes"][topic] = _qos_text(eps[0]) if eps else None
        for topic in self.outputs:
            eps = [ep for ep in node.get_publishers_info_by_topic(full_name(self.ns, topic))
                   if f"{ep.node_namespace.rstrip('/')}/{ep.node_name}" == fqn]
            view["publishes"][topic] = _qos_text(eps[0]) if eps else None
        return view

    def _ticks(self, pubs, arrivals, executor):
        """Answers per tick and the latency of each tick's first answer [s]."""
        counts, latencies = [], []
        for n in range(CHECK_TICKS):
            seen = len(arrivals)
            for topic, pub in pubs.items():
                msg = scripted_input(topic, n, self.ratio_here, self.dt)
                if msg is not None:
                    pub.publish(msg)
            sent = time.monotonic()
            end = sent + self.input_timeout
            while len(arrivals) == seen and time.monotonic() < end:
                executor.spin_once(timeout_sec=0.01)
            if len(arrivals) > seen:
                latencies.append(arrivals[seen] - sent)
                settle = time.monotonic() + SETTLE
                while time.monotonic() < settle:
                    executor.spin_once(timeout_sec=SETTLE)
            counts.append(len(arrivals) - seen)
            if counts[-1] == 0:
                break   # no answer within input_timeout: the run stops here, as lockstep would
        return counts, latencies

    def _report(self, fqn, view, counts, latencies, out):
        role = contract.ROLES[self.role]
        needed = contract.needed_inputs(self.role, self.settings, external=True)
        problems = []
        lines = [f"conformance of {fqn} in the {self.role} role ({len(counts)} of "
                 f"{CHECK_TICKS} scripted {role.loop}-loop ticks):"]
        for topic, qos in view["subscribes"].items():
            need = "needed" if topic in needed else "not needed"
            lines.append(f"  input  {topic:15s} {qos or 'not subscribed'} ({need})")
            if topic in needed and qos is None:
                problems.append(f"does not subscribe {topic}")
            if qos is not None and "best-effort" in qos:
                problems.append(f"subscribes {topic} best-effort")
        for topic, qos in view["publishes"].items():
            lines.append(f"  output {topic:15s} {qos or 'not published'}")
            want = contract.TOPIC_BY_NAME[topic].type
            if qos is None or not qos.startswith(want + ",") or "best-effort" in qos:
                problems.append(f"publishes {topic} as {qos or 'nothing'} (expected {want}, "
                                "reliable)")
        once = sum(1 for c in counts if c == 1)
        lines.append(f"  answers per tick: min {min(counts)}, max {max(counts)}; exactly one "
                     f"in {once} of {len(counts)} ticks")
        if once != len(counts) or len(counts) < CHECK_TICKS:
            bad = next(i for i, c in enumerate(counts) if c != 1) if once != len(counts) else \
                len(counts)
            problems.append(f"tick {bad}: {counts[bad] if bad < len(counts) else 0} answers "
                            f"(expected one within input_timeout {self.input_timeout:g} s)")
        if latencies:
            ms = [x * 1e3 for x in latencies]
            lines.append(f"  answer latency: median {statistics.median(ms):.3f} ms, max "
                         f"{max(ms):.3f} ms (wall time from the tick's inputs)")
        lines.append("  verdict: " + ("conforms" if not problems else
                                      "does NOT conform: " + "; ".join(problems)))
        print("\n".join(lines), file=out, flush=True)
        return 0 if not problems else 1


def run_check(prog: str, vehicle: tuple[str, Mapping[str, Mapping[str, Any]]], role: str,
              timeout: float, out: IO[str] | None = None) -> int:
    """``--check``: the report on stdout; exit status 0 (conforms) or 1."""
    out = out if out is not None else sys.stdout
    try:
        return Check(vehicle, role, timeout).run(out)
    except UserError as exc:
        print(f"{prog}: {exc}", file=sys.stderr)
        return exc.exit_code
