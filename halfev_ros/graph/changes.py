# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Parameters changed at run time in an in-process graph: recorded in the bag, re-applied by
a re-run (``halfev-launch --inputs-from BAG``).

Recorded: every accepted change of a vehicle node's parameter (``ros2 param set
/speed_pi kp 30.0``, a fault parameter of the plant), with the sim time of that
vehicle's plant when the node accepted it, as YAML under the custom_data key
``halfev.parameter_changes`` of the bag's ``metadata.yaml``. The MCAP file is not
touched, so every reader opens the bag as before.

Re-applied: each change at the first look of the running graph at or after its
sim time (the graph's monitor looks every ``graph.inprocess.POLL_PERIOD`` of wall
time), so a re-run follows the recorded changes to within that period, not tick
for tick. A run with one process per node records none (its nodes are not in
the launcher's process); a re-run there says that it does not re-apply them.
"""

import array
import os

import yaml

from halfev_ros.config.yamlsafe import load_yaml
from halfev_ros.io.bag.metadata import read_metadata, write_metadata

CHANGES_KEY = "halfev.parameter_changes"


def _plain(value):
    """A parameter value YAML can hold (rclpy gives arrays as array.array)."""
    if isinstance(value, (array.array, tuple)):
        return list(value)
    return value


def _plant_of(graph, ns):
    for plant in graph.plants:
        if plant.get_namespace() == ns:
            return plant
    return None


class ChangeLog:
    """Keeps the accepted parameter changes of every vehicle node of ``graph``."""

    def __init__(self, graph):
        self.changes = []   # [{"t": sim s, "node": fqn, "name": ..., "value": ...}]
        self.replaying_t = None   # sim time of a recorded change being re-applied
        recorders = {id(r) for r in graph.recorders}
        for node in graph.nodes:
            plant = _plant_of(graph, node.get_namespace())
            if id(node) in recorders or plant is None:
                continue
            node.add_post_set_parameters_callback(
                lambda params, node=node, plant=plant: self._on_set(node, plant, params))

    def _on_set(self, node, plant, params):
        fqn = node.get_fully_qualified_name()
        # a re-applied change keeps its recorded time, so re-runs of re-runs do not drift
        t = plant.plant.time if self.replaying_t is None else self.replaying_t
        for p in params:
            self.changes.append({"t": float(t), "node": fqn, "name": p.name,
                                 "value": _plain(p.value)})

    def write(self, recs):
        """Add the changes of each recorded vehicle to its bag (``recs``: [(namespace,
        recorder parameters)], the bags closed)."""
        for ns, params in recs:
            prefix = ns.rstrip("/") + "/"
            mine = [c for c in self.changes if c["node"].startswith(prefix)
                    and "/" not in c["node"][len(prefix):]]
            path = params["output"]
            if not mine or not os.path.isfile(os.path.join(path, "metadata.yaml")):
                continue
            info = read_metadata(path)
            info.setdefault("custom_data", {})[CHANGES_KEY] = yaml.safe_dump(mine,
                                                                            sort_keys=False)
            write_metadata(path, {"rosbag2_bagfile_information": info})


def recorded_changes(custom):
    """The changes stored in a bag's custom_data map, in sim-time order."""
    text = custom.get(CHANGES_KEY, "")
    changes = load_yaml(text) if text else []
    return sorted(changes or [], key=lambda c: c["t"])


def describe(changes):
    return ", ".join(f"{c['node']} {c['name']}={c['value']!r} at {c['t']:.3f} s"
                     for c in changes)


class ChangeSchedule:
    """Sets the recorded changes on the nodes of ``graph`` as their sim times pass."""

    def __init__(self, graph, changes, log=None):
        from rclpy.parameter import Parameter
        self.Parameter = Parameter
        self.graph = graph
        self.log = log
        self.nodes = {n.get_fully_qualified_name(): n for n in graph.nodes}
        self.pending = [c for c in changes if c["node"] in self.nodes]
        self.missing = [c for c in changes if c["node"] not in self.nodes]

    def apply_due(self):
        """Set every pending change whose sim time the node's plant has reached; returns the
        results of rclpy's set_parameters (a refused change is reported by the caller)."""
        refused = []
        for change in list(self.pending):
            node = self.nodes[change["node"]]
            plant = _plant_of(self.graph, node.get_namespace())
            if plant is None or plant.plant.time + 1e-12 < change["t"]:
                continue
            self.pending.remove(change)
            if self.log is not None:
                self.log.replaying_t = change["t"]
            try:
                result = node.set_parameters([self.Parameter(change["name"],
                                                             value=change["value"])])[0]
            finally:
                if self.log is not None:
                    self.log.replaying_t = None
            if not result.successful:
                refused.append((change, result.reason))
        return refused
