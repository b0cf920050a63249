# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Several vehicles on several cores: each vehicle's graph in a child process of its own.

Every child runs :func:`halfev_ros.tools.launch.inprocess.launch_in_process` for one
vehicle (``python -m halfev_ros.tools.launch.child PLAN``), with the parameters this
launcher built, so a vehicle's run is the one it has alone: lockstep is deterministic per
vehicle. The launcher keeps what the vehicles share: the namespace lock, the refusal of a
taken namespace, the progress line (from the plants' ``/diagnostics``), the signals (a
stop reaches every child) and the summaries. A child that fails stops the others, as a
failed node stops a graph in one process.
"""

import argparse
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from typing import Any

from halfev_ros.graph.params import without_clock
from halfev_ros.graph.processes import (
    EXIT_INTERRUPTED,
    STOP_GRACE,
    StopOnSignal,
    start_process,
    stop_processes,
)
from halfev_ros.graph.progress import PlantProgress, ProgressLines
from halfev_ros.tools.launch.inprocess import PROG, Change, Recorders, Vehicles

CHILD_MODULE = "halfev_ros.tools.launch.child"
# How often the launcher looks at its children [s].
POLL_PERIOD = 0.2


def one_process_reason(args: argparse.Namespace, vehicles: Vehicles,
                       changes: Sequence[Change]) -> str | None:
    """Why the vehicles run in this process (one executor), or None: one process each."""
    if len(vehicles) < 2:
        return "one vehicle"
    if args.one_process:
        return "--one-process"
    if args.foxglove is not None:
        return "--foxglove serves the nodes' publish calls of one process"
    if args.external:
        return "--external: your nodes join one graph"
    if changes:
        return "the recorded parameter changes are re-applied in one graph"
    return None


def write_plan(path: str, vehicle: tuple[str, dict[str, dict[str, Any]]],
               recs: Recorders, wall_limit: float | None) -> None:
    """The child's plan: its vehicle, its recorder (if any) and the wall limit, as JSON. A
    vehicle whose plant does not publish ``/clock`` records none: that clock is another
    process's, whose run starts and ends on its own (its bag has it whole)."""
    ns, params = vehicle
    own_clock = params["plant"].get("publish_clock", True)
    plan = {"vehicle": list(vehicle),
            "recorders": [[r_ns, rp if own_clock else without_clock(rp)]
                          for r_ns, rp in recs if r_ns == ns],
            "wall_limit": wall_limit}
    with open(path, "w", encoding="utf-8") as fh:
        json.dump(plan, fh)


def _outcome(codes: Sequence[int | None], interrupted: bool) -> int:
    """The launcher's exit status from its children's: the first failure's (a child stopped
    for it ends with 130), else 130 when interrupted, else 0."""
    failures = [c for c in codes if c not in (None, 0, EXIT_INTERRUPTED, -signal.SIGINT)]
    if failures:
        return failures[0] if failures[0] > 0 else 1
    if interrupted or any(c not in (None, 0) for c in codes):
        return EXIT_INTERRUPTED
    return 0


def launch_vehicle_processes(vehicles: Vehicles, recs: Recorders, tty: bool,
                             wall_limit: float | None,
                             lines: ProgressLines | None = None) -> int:
    """Run each vehicle's graph in a child process of its own; returns the exit status."""
    tmp = tempfile.mkdtemp(prefix="halfev_launch_")
    monitor = PlantProgress([ns for ns, _ in vehicles]) if tty or lines else None
    procs: list[tuple[str, subprocess.Popen]] = []
    interrupted = False
    try:
        with StopOnSignal() as stop:
            # before the children write: a log through a pipe keeps the order
            print(f"{PROG}: {len(vehicles)} vehicles, each in a process of its own", flush=True)
            for i, vehicle in enumerate(vehicles):
                path = os.path.join(tmp, f"vehicle_{i}.json")
                write_plan(path, vehicle, recs, wall_limit)
                procs.append((vehicle[0], start_process([sys.executable, "-m", CHILD_MODULE,
                                                         path])))
            t0 = time.monotonic()
            while stop.requested is None:
                time.sleep(POLL_PERIOD)
                codes = [p.poll() for _, p in procs]
                if all(c is not None for c in codes) or any(c not in (None, 0) for c in codes):
                    break
                if monitor is not None:
                    _progress(monitor, tty, lines, time.monotonic() - t0)
            interrupted = stop.requested is not None
    except KeyboardInterrupt:   # before the signal guard took over
        interrupted = True
    finally:
        stop_processes([p for _, p in procs], STOP_GRACE)   # the rest, on a failure or stop
        if monitor is not None:
            monitor.close()
        shutil.rmtree(tmp, ignore_errors=True)
    if tty:
        sys.stderr.write("\n")
    codes = [p.returncode for _, p in procs]
    for line in _closing_lines([ns for ns, _ in procs], codes, interrupted):
        print(f"{PROG}: {line}", file=sys.stderr)
    return _outcome(codes, interrupted)


def _closing_lines(names: Sequence[str], codes: Sequence[int | None],
                   interrupted: bool) -> list[str]:
    """What the children did not say themselves: one killed by a signal, and the vehicles
    stopped because another one failed."""
    stop_codes = (EXIT_INTERRUPTED, -signal.SIGINT)
    ended = list(zip(names, codes, strict=True))
    failed = [ns for ns, c in ended if c not in (None, 0) + stop_codes]
    lines = [f"the process of vehicle {ns} was killed ({signal.Signals(-c).name})"
             for ns, c in ended if c is not None and c < 0 and c not in stop_codes]
    stopped = [ns for ns, c in ended if c in stop_codes]
    if failed and stopped and not interrupted:
        lines.append(f"stopped {', '.join(stopped)} after {', '.join(failed)} failed")
    return lines


def _progress(monitor: PlantProgress, tty: bool, lines: ProgressLines | None,
              wall: float) -> None:
    text = monitor.text()
    if lines is not None:
        if lines.due():
            lines.write(text)
    elif tty:
        sys.stderr.write(f"\r{text}{wall:7.1f} s wall ")
        sys.stderr.flush()
