# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""``halfev-launch``'s graph in this process: its progress line, its run and its closing lines."""

from __future__ import annotations

import sys
from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING, Any

from halfev_ros.errors import UserError
from halfev_ros.graph import refused as refusal
from halfev_ros.graph.changes import ChangeLog, ChangeSchedule, describe
from halfev_ros.graph.inprocess import InProcessGraph
from halfev_ros.graph.processes import EXIT_INTERRUPTED, StopOnSignal
from halfev_ros.graph.progress import ProgressLines
from halfev_ros.model.plant.kernel import Y_V

if TYPE_CHECKING:
    from halfev_ros.graph.external import ExternalNodes
    from halfev_ros.graph.inprocess_view import InProcessView
    from halfev_ros.nodes.plant.node import PlantNode

# [(namespace, {node: its parameters})] of the vehicles; [(namespace, recorder parameters)]
Vehicles = list[tuple[str, dict[str, dict[str, Any]]]]
Recorders = list[tuple[str, dict[str, Any]]]
Change = Mapping[str, Any]       # a recorded parameter change (graph.changes)

PROG = "halfev-launch"
MPS_TO_KMH = 3.6


def progress_line(plants: Sequence[PlantNode], wall: float,
                  lines: ProgressLines | None = None) -> None:
    """One stderr line over itself: every plant's sim time and speed, and the RTF; with
    ``lines`` (a non-terminal) that text as a line of its own every 10 s instead."""
    if lines is not None:
        if lines.due():
            lines.write(progress_text(plants, wall))
        return
    sys.stderr.write("\r" + progress_text(plants, wall))
    sys.stderr.flush()


def progress_text(plants: Sequence[PlantNode], wall: float) -> str:
    """Every plant's sim time and speed, and the real-time factor of the first."""
    parts = []
    for p in plants:
        ns = p.get_namespace()
        t = p.plant.time
        v = p.plant.y[Y_V] * MPS_TO_KMH
        vref = p.scenario.speed_ref(t) * MPS_TO_KMH
        parts.append(f"{ns if ns != '/' else ''} t {t:7.3f} s  v {v:6.2f} km/h (ref {vref:6.2f})")
    rtf = plants[0].plant.time / wall if wall > 0 else 0.0
    return " | ".join(parts) + f"  RTF {rtf:5.3f}x "


def rejected_notes(graph: InProcessGraph) -> list[str]:
    """Lines for the inputs the nodes rejected (docs/robustness.md: each replaced by its
    safe value), as their statuses on /diagnostics count them (``rejected.<topic>``)."""
    lines = []
    for node in graph.nodes:
        guard = getattr(node, "guard", None)
        for topic, n in sorted(guard.rejected.items() if guard is not None else ()):
            lines.append(f"{node.get_fully_qualified_name()}: {n} '{topic}' message(s) "
                         "rejected (malformed, out of range or an invalid Hall code)")
    return lines


def report_graph(graph: InProcessGraph, failed: Sequence[Any]) -> int:
    """Exit status and the closing lines of an in-process run."""
    if graph.stop_requested:
        print(f"{PROG}: interrupted, shutting down (the log is closed)", file=sys.stderr)
        return EXIT_INTERRUPTED
    for line in graph.notes() + rejected_notes(graph):   # dropped, rejected, fail-safe
        print(f"{PROG}: warning: {line}", file=sys.stderr)
    if failed:
        for node in failed:
            print(f"{PROG}: node {node.get_fully_qualified_name()} failed: {node.failure}",
                  file=sys.stderr)
        return max(node.exit_code for node in failed)
    for p in graph.plants:
        print(f"{PROG}: {p.get_namespace()} plant completed {p.plant.time:.3f} s of sim time")
    return 0


def follow_changes(graph: InProcessGraph, changes: Sequence[Change], tty: bool,
                   log: ChangeLog | None, lines: ProgressLines | None = None
                   ) -> Callable[[Sequence[PlantNode], float], None]:
    """The graph's progress callback (the progress line on a terminal); the recorded parameter
    changes are re-applied at the ticks of their sim times (see graph.changes)."""
    def refused(change: Change, reason: str) -> None:
        print(f"{PROG}: recorded change refused: {describe([change])}: {reason}",
              file=sys.stderr)
    schedule = ChangeSchedule(graph, changes, log, refused)
    if schedule.missing:
        print(f"{PROG}: recorded changes of nodes this run does not have, not applied: "
              f"{describe(schedule.missing)}", file=sys.stderr)

    def progress(plants: Sequence[PlantNode], wall: float) -> None:
        if tty or lines is not None:
            progress_line(plants, wall, lines)
    return progress


def launch_in_process(vehicles: Vehicles, recs: Recorders, tty: bool, wall_limit: float | None,
                      changes: Sequence[Change] = (), external: ExternalNodes | None = None,
                      lines: ProgressLines | None = None, *,
                      view: InProcessView | None = None) -> int:
    """Run the graph in this process on one executor; returns the exit status. ``view``:
    the in-process Foxglove view (started: the nodes' publish calls feed it)."""
    graph: InProcessGraph | None = None
    log: ChangeLog | None = None

    # SIGINT/SIGTERM only set a flag, so no callback (e.g. the recorder's bag write)
    # is interrupted half-way; before the graph exists they interrupt as usual (and the flag
    # is checked once it exists: an interrupt raised in a finalizer is dropped by Python)
    def request_stop() -> None:
        if graph is None:
            raise KeyboardInterrupt
        graph.request_stop()

    with StopOnSignal(request_stop) as signals:
        try:
            graph = InProcessGraph(vehicles, recs, external=external)
            if signals.requested is not None:
                raise KeyboardInterrupt
            if view is not None:   # its event topics, from a node on the graph's executor
                view.attach(graph)
            log = ChangeLog(graph) if recs else None
            failed = graph.spin(follow_changes(graph, changes, tty, log, lines), wall_limit)
            if tty:
                sys.stderr.write("\n")
            return report_graph(graph, failed)
        except KeyboardInterrupt:
            print(f"\n{PROG}: interrupted, shutting down", file=sys.stderr)
            return EXIT_INTERRUPTED
        except UserError as exc:
            print(f"{PROG}: {exc}", file=sys.stderr)
            return exc.exit_code
        except TimeoutError as exc:
            print(f"{PROG}: {exc}", file=sys.stderr)
            return 1
        finally:
            refused = graph.refused_at_start() if graph is not None else None
            if view is not None:
                view.detach()
            if graph is not None:
                graph.shutdown()   # closes the bags
            if refused:   # the bags hold another graph's traffic, no run of this launch
                for line in refusal.discard_refused_bags(recs, refused):
                    print(f"{PROG}: {line}", file=sys.stderr)
            elif log is not None:
                log.write(recs)

