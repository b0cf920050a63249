# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The progress of a graph of node processes, from each plant's ``diagnostics``.

The plant publishes its tick, sim time and real-time factor there once per wall
second (an event topic). The launcher reads nothing else: a reader of a tick
topic would count among the subscribers a lockstep plant waits for, and could
let it start before the recorder is connected.
"""

import json

from halfev_ros.graph.params import node_fqn


def progress_text(latest, namespaces):
    """Each plant's sim time and the first one's real-time factor, for the progress line.

    ``latest``: {plant fully qualified name: its latest diagnostics (dict)}.
    """
    parts = []
    for ns in namespaces:
        d = latest.get(node_fqn(ns, "plant"))
        label = ns if ns not in ("", "/") else ""
        if d is None:
            parts.append(f"{label} waiting for the plant".lstrip())
        else:
            parts.append(f"{label} t {d.get('sim_time', 0.0):7.3f} s".lstrip())
    first = latest.get(node_fqn(namespaces[0], "plant"), {}) if namespaces else {}
    rtf = first.get("real_time_factor")
    tail = f"  RTF {rtf:5.3f}x" if rtf is not None else ""
    return " | ".join(parts) + tail + "  "


class PlantProgress:
    """A small rclpy node that keeps the latest ``diagnostics`` of each vehicle's plant.

    Created on the first :meth:`text` call (inside the launcher's signal guard),
    spun there without blocking; :meth:`close` ends it.
    """

    # Callbacks taken per text() call at most: diagnostics come once a second per node.
    SPINS = 20

    def __init__(self, namespaces):
        self.namespaces = list(namespaces)
        self.latest = {}
        self.received = 0  # diagnostics messages taken, of any node
        self._ros = None   # (context, node, executor) once started

    def _start(self):
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from std_msgs.msg import String
        from halfev_ros.nodes.common import LATCHED_QOS
        context = Context()
        rclpy.init(args=[], context=context)
        node = rclpy.create_node("launch_progress", context=context,
                                 start_parameter_services=False)
        for ns in dict.fromkeys(self.namespaces):
            node.create_subscription(String, node_fqn(ns, "diagnostics"), self.on_diagnostics,
                                     LATCHED_QOS)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        self._ros = (context, node, executor)

    def on_diagnostics(self, msg):
        """Keep a plant's latest diagnostics (every node publishes on the topic)."""
        self.received += 1
        try:
            data = json.loads(msg.data)
        except ValueError:
            return
        name = data.get("node") if isinstance(data, dict) else None
        if isinstance(name, str) and name.rsplit("/", 1)[-1] == "plant":
            self.latest[name] = data

    def text(self):
        """The progress text now (``run_processes``' ``progress`` callback)."""
        if self._ros is None:
            self._start()
        executor = self._ros[2]
        for _ in range(self.SPINS):   # what arrived, without waiting for more
            received = self.received
            executor.spin_once(timeout_sec=0.0)
            if self.received == received:
                break
        return progress_text(self.latest, self.namespaces)

    def close(self):
        if self._ros is None:
            return
        import rclpy
        context, node, executor = self._ros
        self._ros = None
        executor.remove_node(node)
        executor.shutdown(timeout_sec=0.0)
        node.destroy_node()
        rclpy.try_shutdown(context=context)
