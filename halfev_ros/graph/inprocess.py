# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""All nodes of all vehicles in one rclpy context on one EventsExecutor.

The fastest way to run the graph (``halfev-launch`` without ``--processes``);
the benchmark and the tests use it too. rclpy is imported inside the methods so
that importing this module does not load ROS. The constructor brings the managed
nodes up (:func:`halfev_ros.graph.lifecycle.bring_up_in_process`) from the
caller's thread before anything spins: every node configured, the recorders
subscribed, the controllers activated once their outputs are matched, the plants
last.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import TYPE_CHECKING, Any, Protocol, cast

from halfev_ros.graph.lifecycle import bring_up_in_process, take_down_user
from halfev_ros.graph.params import graph_nodes
from halfev_ros.graph.simtime import share_clock_subscription

if TYPE_CHECKING:   # rclpy is imported where a graph starts
    from rclpy.context import Context
    from rclpy.node import Node

    from halfev_ros.graph.external import ExternalNodes

# How often the spin checks for completion, prints progress and enforces the wall limit [s].
POLL_PERIOD = 0.5
# drain: the recorders are done once their counts hold still this long [s], or after LIMIT.
DRAIN_QUIET = 0.1
DRAIN_LIMIT = 5.0
# Time the executor gets to shut down [s].
EXECUTOR_SHUTDOWN = 1.0


def _overrides(values):
    from rclpy.parameter import Parameter
    return [Parameter(k, value=v) for k, v in values.items()]


def _node_classes():
    from halfev_ros.nodes.commutation import CommutationNode
    from halfev_ros.nodes.current_pi import CurrentPINode
    from halfev_ros.nodes.driver import DriverNode
    from halfev_ros.nodes.plant import PlantNode
    from halfev_ros.nodes.speed_pi import SpeedPINode
    from halfev_ros.nodes.traction import TractionNode
    return {"plant": PlantNode, "driver": DriverNode, "speed_pi": SpeedPINode,
            "traction": TractionNode, "current_pi": CurrentPINode,
            "commutation": CommutationNode}


def _managed(nodes, roles):
    """{fqn: (node, role)} of the managed (lifecycle) nodes among the user's ``nodes``."""
    from rclpy.lifecycle import LifecycleNode
    out = {}
    for node in nodes:
        if isinstance(node, LifecycleNode):
            fqn = node.get_fully_qualified_name()
            out[fqn] = (node, roles.get(fqn, node.get_name()))
    return out


def tapped_topics(namespace: str, vehicles: Sequence[tuple[str, Mapping[str, Any]]]
                  ) -> list[str]:
    """Resolved names of the tick topics a recorder in ``namespace`` takes from the publish
    calls of this process: those whose producer is a node of ours of that vehicle (not a
    role the user's node plays), and ``/clock`` when a plant of ours publishes it."""
    from halfev_ros import contract
    roles: tuple[str, ...] = ()
    clock = False
    for ns, params in vehicles:
        ours = graph_nodes(params)
        if ns == namespace:
            roles = ours
        clock = clock or ("plant" in ours and params["plant"].get("publish_clock", True))
    prefix = namespace.rstrip("/")
    out = ["/clock"] if clock else []
    out += [f"{prefix}/{t.name}" for t in contract.TOPICS + contract.OPTIONAL_TOPICS
            if not t.name.startswith("/") and t.source in roles]   # every one a tick topic
    return out


class FailedNode(Protocol):
    """A node that ended its run with a failure (ours, or a user's that says so)."""

    exit_code: int
    failure: str | None

    def get_name(self) -> str: ...

    def get_fully_qualified_name(self) -> str: ...


class InProcessGraph:
    """All nodes of all vehicles in one rclpy context and one EventsExecutor.

    ``vehicles``: [(namespace, graph.params.node_parameters)], ``record_params``:
    [(namespace, graph.params.recorder_parameters)]. Without a ``context`` the graph
    makes its own and installs no signal handlers: its owner handles SIGINT/SIGTERM
    (``halfev-launch`` only sets a flag, :meth:`request_stop`, so no callback such as
    the recorder's bag write is interrupted half-way). ``external``: a
    :class:`halfev_ros.graph.external.ExternalNodes` waited for before the bring-up.
    ``user_nodes``: rclpy nodes of the user's in ``context``, in the roles the
    vehicles' ``external_roles`` leave out (:mod:`halfev_ros.testing`); they spin on the
    same executor and are left to their owner to destroy. A plain node is used as it is;
    a managed one (``rclpy.lifecycle.LifecycleNode``, unconfigured; ``user_roles``
    {fully qualified name: role}) is configured and activated in its role's place of the
    bring-up, and :meth:`take_down_user` deactivates, cleans up and shuts it down.
    ``tap_recording``: the recorders take the tick topics of our nodes from their publish
    calls (:func:`tapped_topics`; the same bag, without a DDS reader per topic); False:
    through DDS readers, as a recorder in its own process does.
    """

    def _check_stop(self):
        if self.stop_requested:
            raise KeyboardInterrupt

    def __init__(self, vehicles: Iterable[tuple[str, Mapping[str, Mapping[str, Any]]]],
                 record_params: Iterable[tuple[str, Mapping[str, Any]]] | None = None,
                 context: Context | None = None, external: ExternalNodes | None = None,
                 user_nodes: Iterable[Node] = (),
                 user_roles: Mapping[str, str] | None = None, *,
                 tap_recording: bool = True) -> None:
        import rclpy
        from rclpy.experimental import EventsExecutor
        from rclpy.task import Future
        self.rclpy = rclpy
        self.own_context = context is None
        self.stop_requested = False
        self.context = self._own_context() if context is None else context
        self.executor = EventsExecutor(context=self.context)
        self.wake: Future[str] = Future()
        self.nodes: list[Any] = []       # our nodes (halfev_ros.nodes), all vehicles
        self.plants: list[Any] = []      # their plants
        self.recorders: list[Any] = []   # halfev_ros.nodes.recorder.Recorder
        self.user_nodes = list(user_nodes)
        self.user_managed = _managed(self.user_nodes, user_roles or {})
        try:
            for node in self.user_nodes:
                self.executor.add_node(node)
                done: Any = getattr(node, "done", None)   # a LawNode's Future
                if hasattr(done, "add_done_callback"):
                    done.add_done_callback(self._node_done)
            vehicles = list(vehicles)
            self._add_vehicles(vehicles)
            self._add_recorders(record_params or (), vehicles, tap_recording)
            share_clock_subscription(self.nodes + self.recorders)   # one /clock reader
            if external:   # the user's nodes in the roles left out (graph.external)
                external.wait(self._check_stop)
            bring_up_in_process(self.nodes, external.managed if external else None,
                                self.user_managed)
            self._check_taps()
        except Exception:
            self.shutdown()
            raise

    def _own_context(self):
        from rclpy.context import Context
        from rclpy.signals import SignalHandlerOptions
        context = Context()
        self.rclpy.init(args=[], context=context, signal_handler_options=SignalHandlerOptions.NO)
        return context

    def _add_vehicles(self, vehicles):
        from halfev_ros.nodes.qos import refuse_lockstep_qos_overrides
        classes = _node_classes()
        for ns, params in vehicles:
            for name in graph_nodes(params):
                node = classes[name](namespace=ns, context=self.context,
                                     parameter_overrides=_overrides(params[name]))
                self.nodes.append(node)
                refuse_lockstep_qos_overrides(node)
                node.done.add_done_callback(self._node_done)
                if name == "plant":
                    self.plants.append(node)
                self.executor.add_node(node)

    def _add_recorders(self, record_params, vehicles, tapping):
        """The recorders; ``tapping``: each a tap (:mod:`halfev_ros.nodes.tap`) on the tick
        topics that our nodes publish in this process (:func:`tapped_topics`), installed
        before the bring-up configures the nodes and makes their publish functions."""
        if not record_params:
            return
        from halfev_ros.nodes import tap
        from halfev_ros.nodes.recorder import Recorder
        for ns, rp in record_params:
            topics = tapped_topics(ns, vehicles) if tapping else []
            rec = Recorder(namespace=ns, context=self.context, parameter_overrides=_overrides(rp),
                           tap_topics=topics)
            self.recorders.append(rec)
            if topics:
                tap.install(rec)
            self.executor.add_node(rec)

    def _check_taps(self):
        """Every tapped topic is fed by a publish function (else it would go unrecorded)."""
        for rec in self.recorders:
            lost = rec.untapped()
            if lost:
                raise RuntimeError(f"recorder {rec.get_fully_qualified_name()}: no publisher "
                                   f"of this process feeds {', '.join(lost)}")

    def take_down_user(self) -> list[str]:
        """Deactivate, clean up and shut down the user's managed nodes (once); one line per
        failed transition."""
        user, self.user_managed = self.user_managed, {}
        return take_down_user(user)

    def failed(self) -> list[FailedNode]:
        """Our nodes and recorders that failed, and the user's nodes that say so (a LawNode:
        ``exit_code`` and ``failure``)."""
        return [cast(FailedNode, n) for n in self.nodes + self.recorders + self.user_nodes
                if getattr(n, "exit_code", 0)]

    def _node_done(self, _future):
        if (all(p.finished for p in self.plants) or self.failed()) and not self.wake.done():
            self.wake.set_result("done")

    def notes(self) -> list[str]:
        """Lines for the end of the run: messages dropped before a node (foreign publishers,
        losses, stale inputs, held-back outputs) and the fail-safe ticks of paced plants."""
        from halfev_ros.nodes.guard import KINDS
        lines = []
        for node in self.nodes:
            guard = node.guard
            for kind, per_topic in sorted(guard.dropped.items()):
                for topic, n in sorted(per_topic.items()):
                    who = (guard.pins.foreign_names(topic)
                           if kind == "foreign" and guard.pins is not None else [])
                    lines.append(f"{node.get_fully_qualified_name()}: {n} '{topic}' message(s) "
                                 f"{KINDS.get(kind, kind)}" + (f" ({', '.join(who)})" if who
                                                               else ""))
        for plant in self.plants:
            if plant.paced is not None and plant.started:
                level, text = plant.paced.failsafe_verdict(plant.tick)
                if level:
                    lines.append(f"{plant.get_fully_qualified_name()}: {text}")
        return lines

    def refused_at_start(self) -> str | None:
        """The reason if a plant refused its start (its run never began), else None."""
        for plant in self.plants:
            if not plant.started and plant.failure:
                return plant.failure
        return None

    def request_stop(self) -> None:
        """Stop the run soon (safe from a signal handler: only sets a flag and wakes the spin)."""
        self.stop_requested = True
        for plant in self.plants:
            plant.stop(0)  # no further tick: the event stream ends and the spin returns
        if not self.wake.done():
            self.wake.set_result("stop")

    def spin(self, progress: Callable[[Sequence[Any], float], None] | None = None,
             wall_limit: float | None = None, poll: float = POLL_PERIOD) -> list[FailedNode]:
        """Run until every plant finished, a node failed or a stop was requested.

        Returns the failed nodes. The EventsExecutor only returns from a spin when
        its future completes (under a steady stream of events the timeout is not
        reached), so every reason to stop completes ``self.wake``: any node's
        ``done``, a signal (:meth:`request_stop`) or the monitor timer below, which
        also prints the progress line and enforces ``wall_limit``.
        """
        import rclpy
        from rclpy.clock import Clock, ClockType
        t0 = time.monotonic()
        timeout: list[float] = []

        def check():
            if all(p.finished for p in self.plants) or self.failed() or self.stop_requested:
                if not self.wake.done():
                    self.wake.set_result("done")
                return
            now = time.monotonic()
            if progress is not None:
                progress(self.plants, now - t0)
            if wall_limit is not None and now - t0 > wall_limit:
                timeout.append(now - t0)
                self.request_stop()

        monitor = rclpy.create_node("halfev_launch_monitor", context=self.context,
                                    start_parameter_services=False)
        monitor.create_timer(poll, check, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.executor.add_node(monitor)
        try:
            while self.context.ok() and not self.wake.done():
                self.executor.spin_until_future_complete(self.wake, timeout_sec=poll)
                check()
        finally:
            self.executor.remove_node(monitor)
            monitor.destroy_node()
        if timeout:
            raise TimeoutError(f"graph did not finish within {wall_limit} s of wall time")
        if self.failed():
            for plant in self.plants:  # no further tick: e.g. a recorder that cannot write
                plant.stop(plant.exit_code)
        # refused at its start: nothing of this run is in flight, and spinning on would let
        # the controllers answer the other graph's ticks (its readers then hold them up)
        if self.refused_at_start() is None:
            self.drain()
        return self.failed()

    def drain(self, quiet: float = DRAIN_QUIET, limit: float = DRAIN_LIMIT) -> None:
        """Keep spinning until the recorders have taken every message in flight."""
        if not self.recorders:
            return
        from rclpy.task import Future
        t_end = time.monotonic() + limit
        last = None
        while time.monotonic() < t_end and self.context.ok():
            self.executor.spin_until_future_complete(Future(), timeout_sec=quiet)
            counts = [sum(s["received"] for s in r.stats().values()) for r in self.recorders]
            if counts == last:
                return
            last = counts

    def shutdown(self) -> None:
        from halfev_ros.nodes import tap
        for rec in self.recorders:
            rec.close()
            tap.remove(rec)
        for node in getattr(self, "nodes", []) + getattr(self, "recorders", []):
            try:
                if self.executor is not None:
                    self.executor.remove_node(node)
            except Exception:  # noqa: BLE001 - already removed
                pass
            node.destroy_node()
        for node in getattr(self, "user_nodes", []):
            with contextlib.suppress(Exception):  # already removed
                self.executor.remove_node(node)
        self.nodes = []
        self.recorders = []
        self.user_nodes = []
        if getattr(self, "executor", None) is not None:
            self.executor.shutdown(timeout_sec=EXECUTOR_SHUTDOWN)
            self.executor = None  # type: ignore[assignment]  # shut down, never spun again
        if self.own_context:
            self.rclpy.try_shutdown(context=self.context)
