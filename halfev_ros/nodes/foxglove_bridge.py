# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The running graph in Foxglove: a process that reads the graph's topics and serves them
(:class:`halfev_ros.io.foxglove.LiveView`), started by ``halfev-launch --foxglove``.

    python -m halfev_ros.nodes.foxglove_bridge --port 8765 [--host 127.0.0.1]
        [--namespace /car1 ...] [--current-rate HZ]

Every speed-loop topic of each vehicle (``contract.TICK_LOOP``), ``/clock``, ``faults``
and ``/diagnostics`` are served at full rate; the current-loop topics (``hall``,
``phase_currents``, ``duty``, ``gates``) at most ``--current-rate`` messages per second
of sim time and per wall second (the latest message each time). Log time: the message's
header stamp where it has one, else the latest ``/clock`` (both sim time).

Details: docs/nodes.md.
"""

import argparse
import signal
import sys
from collections.abc import Sequence
from typing import Any

from halfev_ros import contract
from halfev_ros.io.cdr.message import clock_time_ns, header_stamp_ns_from_bytes
from halfev_ros.io.diagnostics import TOPIC as DIAGNOSTICS
from halfev_ros.io.foxglove import DEFAULT_HOST, DEFAULT_PORT, Decimator, LiveView

DEFAULT_CURRENT_RATE = 200.0    # Hz: current-loop messages served per second (of sim time)
SPEED_DEPTH = 1000              # speed-loop history: a burst the bridge catches up on
STAMPED = {"sensor_msgs/msg/JointState", "sensor_msgs/msg/BatteryState", "nav_msgs/msg/Odometry"}


def served_topics(namespaces: Sequence[str]) -> list[tuple[str, str, str]]:
    """``[(topic, type, loop)]`` the bridge serves: ``loop`` is ``"speed"``, ``"current"``
    or ``"event"``."""
    out = [("/clock", "rosgraph_msgs/msg/Clock", "speed"),
           (DIAGNOSTICS, contract.TOPIC_BY_NAME[DIAGNOSTICS].type, "event")]
    for ns in namespaces:
        prefix = "/" + ns.strip("/") if ns.strip("/") else ""
        for t in contract.TOPICS + contract.OPTIONAL_TOPICS:
            if t.name.startswith("/"):
                continue
            out.append((f"{prefix}/{t.name}", t.type, contract.TICK_LOOP[t.name]))
        out.append((f"{prefix}/faults", contract.TOPIC_BY_NAME["faults"].type, "event"))
    return out


class Bridge:
    """The subscriptions of :func:`served_topics` feeding a :class:`LiveView`."""

    def __init__(self, view: Any, namespaces: Sequence[str], current_rate: float) -> None:
        import rclpy
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
        self.view = view
        self.node = rclpy.create_node("halfev_foxglove_bridge")
        # current-loop subscriptions on a node no executor spins: taken on the timer only
        self.poll_node = rclpy.create_node("halfev_foxglove_bridge_poll")
        self.clock_ns = 0
        self.counts: dict[str, int] = {}           # messages served per topic
        self.decimate = Decimator(current_rate)
        self.polled = []
        for topic, type_name, loop in served_topics(namespaces):
            cls = contract.msg_class(type_name)
            depth = 1 if loop == "current" else SPEED_DEPTH
            qos = QoSProfile(depth=depth, history=HistoryPolicy.KEEP_LAST,
                             reliability=ReliabilityPolicy.BEST_EFFORT)
            if loop == "current":
                sub = self.poll_node.create_subscription(cls, topic, lambda m: None, qos,
                                                         raw=True)
                self.polled.append((topic, sub))
                continue
            self.node.create_subscription(cls, topic, self._forward(topic, type_name), qos,
                                          raw=True)
        if self.polled and current_rate > 0:
            self.node.create_timer(1.0 / current_rate, self._poll)

    def _forward(self, topic, type_name):
        stamped = type_name in STAMPED

        def callback(data):
            if topic == "/clock":
                self.clock_ns = clock_time_ns(data)
                t = self.clock_ns
            elif stamped:
                stamp = header_stamp_ns_from_bytes(data)
                t = self.clock_ns if stamp is None else stamp
            else:
                t = self.clock_ns
            self.view.log(topic, data, t)
            self.counts[topic] = self.counts.get(topic, 0) + 1
        return callback

    def _poll(self):
        for topic, sub in self.polled:
            with sub.handle:
                got = sub.handle.take_message(sub.msg_type, True)
            if got is None:
                continue
            if self.decimate.keep(topic, self.clock_ns):
                self.view.log(topic, got[0], self.clock_ns)

    def destroy(self) -> None:
        """Destroy the bridge's nodes."""
        self.poll_node.destroy_node()
        self.node.destroy_node()


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="halfev-foxglove-bridge",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("--host", default=DEFAULT_HOST)
    ap.add_argument("--port", type=int, default=DEFAULT_PORT)
    ap.add_argument("--namespace", action="append", default=None)
    ap.add_argument("--current-rate", type=float, default=DEFAULT_CURRENT_RATE)
    args = ap.parse_args(argv)
    import rclpy
    from rclpy.experimental import EventsExecutor
    from rclpy.signals import SignalHandlerOptions

    from halfev_ros.errors import UserError
    try:
        view = LiveView(args.host, args.port, [(t, ty) for t, ty, _ in
                                               served_topics(args.namespace or ["/"])])
    except UserError as exc:
        print(f"halfev-foxglove-bridge: {exc}", file=sys.stderr, flush=True)
        return 2
    stop = []
    rclpy.init(args=[sys.argv[0]], signal_handler_options=SignalHandlerOptions.NO)
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    signal.signal(signal.SIGINT, lambda *_: stop.append(1))
    bridge = Bridge(view, args.namespace or ["/"], args.current_rate)
    # said once the subscriptions exist: the launcher starts the graph after this line
    print(f"serving {view.address}", flush=True)
    ex = EventsExecutor()
    ex.add_node(bridge.node)
    failures = 0
    try:
        while not stop:
            try:
                ex.spin_once(timeout_sec=0.1)
            except Exception as exc:  # noqa: BLE001 - one bad message must not end the view
                failures += 1
                if failures == 1:
                    print(f"halfev-foxglove-bridge: a message was not served: {exc!r}",
                          file=sys.stderr, flush=True)
    finally:
        print("served: " + ", ".join(f"{k} {v}" for k, v in sorted(bridge.counts.items())),
              file=sys.stderr, flush=True)
        ex.shutdown(timeout_sec=1.0)
        bridge.destroy()
        view.close()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
