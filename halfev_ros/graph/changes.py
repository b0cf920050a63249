# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Parameters changed at run time in an in-process graph: recorded in the bag, re-applied by
a re-run (``halfev-launch --inputs-from BAG``).

:class:`ChangeLog` keeps every accepted change of a vehicle node's parameter with the
sim time the node changed it at and writes them into the bag's ``metadata.yaml``
(custom_data ``halfev.parameter_changes``; the MCAP file is not touched).
:class:`ChangeSchedule` re-applies each at the speed-loop tick of its sim time, with the
node's sim clock at that tick, so a re-run's bag holds the same change times. Details:
docs/launch.md, "Parameters changed at run time".
"""

from __future__ import annotations

import array
import os
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import TYPE_CHECKING, Any

import yaml

from halfev_ros.config.yamlsafe import load_yaml
from halfev_ros.io.bag.metadata import read_metadata, write_metadata

if TYPE_CHECKING:
    from halfev_ros.graph.inprocess import InProcessGraph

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


def _sim_clock(node):
    """``node``'s clock if it runs on sim time (``use_sim_time``), else None."""
    clock = node.get_clock()
    return clock if getattr(clock, "ros_time_is_active", False) else None


def _change_time(node, plant):
    """The sim time [s] of a change ``node`` accepts now: its sim clock (the stamp of the
    change on ``/parameter_events``), the plant's latest ``/clock`` for the plant."""
    clock = _sim_clock(node)
    ns = clock.now().nanoseconds if clock is not None else plant.speed_tick_ns
    return ns / 1e9


class ChangeLog:
    """Keeps the accepted parameter changes of every vehicle node of ``graph``."""

    def __init__(self, graph: InProcessGraph) -> None:
        self.changes: list[dict[str, Any]] = []   # [{"t": sim s, "node": fqn, "name", "value"}]
        self.replaying_t: float | None = None   # sim time of a recorded change re-applied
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
        t = _change_time(node, plant) if self.replaying_t is None else self.replaying_t
        for p in params:
            self.changes.append({"t": float(t), "node": fqn, "name": p.name,
                                 "value": _plain(p.value)})

    def write(self, recs: Iterable[tuple[str, Mapping[str, Any]]]) -> None:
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


def recorded_changes(custom: Mapping[str, str]) -> list[dict[str, Any]]:
    """The changes stored in a bag's custom_data map, in sim-time order."""
    text = custom.get(CHANGES_KEY, "")
    changes = load_yaml(text) if text else []
    return sorted(changes or [], key=lambda c: c["t"])


def describe(changes: Iterable[Mapping[str, Any]]) -> str:
    return ", ".join(f"{c['node']} {c['name']}={c['value']!r} at {c['t']:.3f} s"
                     for c in changes)


class ChangeSchedule:
    """Sets the recorded changes on the nodes of ``graph`` at the speed-loop ticks of their
    sim times (the plants' ``on_speed_tick``); ``report(change, reason)`` is called for a
    change its node refuses."""

    def __init__(self, graph: InProcessGraph, changes: Sequence[Mapping[str, Any]],
                 log: ChangeLog | None = None,
                 report: Callable[[Mapping[str, Any], str], None] | None = None) -> None:
        from rclpy.clock_type import ClockType
        from rclpy.parameter import Parameter
        from rclpy.time import Time
        self.Parameter, self.Time, self.ROS_TIME = Parameter, Time, ClockType.ROS_TIME
        self.graph = graph
        self.log = log
        self.nodes = {n.get_fully_qualified_name(): n for n in graph.nodes}
        # {id(plant): [(t ns, change)] in time order}
        self.pending: dict[int, list[tuple[int, Mapping[str, Any]]]] = {}
        self.missing: list[Mapping[str, Any]] = []
        self.report = report
        for change in changes:
            node = self.nodes.get(change["node"])
            plant = _plant_of(graph, node.get_namespace()) if node is not None else None
            if plant is None:
                self.missing.append(change)
                continue
            self.pending.setdefault(id(plant), []).append((round(change["t"] * 1e9), change))
            plant.on_speed_tick = self._on_speed_tick
        for due in self.pending.values():
            due.sort(key=lambda item: item[0])

    def _on_speed_tick(self, plant):
        due = self.pending.get(id(plant))
        while due and due[0][0] <= plant.speed_tick_ns:
            _, change = due.pop(0)
            self._apply(change, plant.speed_tick_ns)
        if not due:
            plant.on_speed_tick = None

    def _apply(self, change, t_ns):
        node = self.nodes[change["node"]]
        clock = _sim_clock(node)
        if clock is not None:   # the /clock of this tick is on its way to the node: its time
            clock.set_ros_time_override(self.Time(nanoseconds=t_ns, clock_type=self.ROS_TIME))
        if self.log is not None:   # the tick's time (an older bag's time between two ticks)
            self.log.replaying_t = t_ns / 1e9
        try:
            result = node.set_parameters([self.Parameter(change["name"],
                                                         value=change["value"])])[0]
        finally:
            if self.log is not None:
                self.log.replaying_t = None
        if not result.successful and self.report is not None:
            self.report(change, result.reason)
