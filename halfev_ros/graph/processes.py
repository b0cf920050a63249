# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The graph with one process per node, each started the way ``ros2 run`` starts it.

``halfev-launch --processes`` runs :func:`run_processes`; ``halfev-soak`` and
``halfev-bench`` start the same processes (:func:`start_graph`: unconfigured, then
brought up through their lifecycle services) and stop them with the one teardown,
:func:`stop_graph`: the nodes first, the recorders last, so every bag is closed with
what was published. Signals only set a flag (:class:`StopOnSignal`); each node has a
process group of its own. Details: docs/launch.md, "One process per node".
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import TYPE_CHECKING, Any

from halfev_ros.errors import EXIT_INTERRUPTED, UserError  # noqa: F401 - importers' name
from halfev_ros.graph.lifecycle import BringUpError, LifecycleManager
from halfev_ros.graph.params import graph_nodes, node_fqn, write_params_file
from halfev_ros.graph.refused import discard_refused_bags
from halfev_ros.nodes.signals import (  # noqa: F401 - importers' names
    StopOnSignal,
    raise_interrupt,
)

if TYPE_CHECKING:
    from halfev_ros.graph.external import ExternalNodes
    from halfev_ros.graph.progress import ProgressLines

# Plant settle time [s] after its graph is connected: other processes' writers may match
# a moment after this one's (node_parameters' start_delay for a run with processes).
PROCESS_START_DELAY = 1.0
# How often run_processes looks at its children [s].
POLL_PERIOD = 0.2
# Time the recorders get after the plants finished, for the messages still in flight [s].
RECORDER_DRAIN = 1.0
# Time a node process gets to shut down cleanly after SIGINT before it is killed [s].
STOP_GRACE = 10.0


def executable(node: str) -> list[str]:
    """How ``ros2 run halfev_ros <node>`` starts ``node``: the ament index prefix's lib/ entry
    (from a source tree without one: the node module)."""
    try:
        from ament_index_python.packages import get_package_prefix
        path = os.path.join(get_package_prefix("halfev_ros"), "lib", "halfev_ros", node)
        if os.access(path, os.X_OK):
            return [path]
    except Exception:  # noqa: BLE001 - not installed: run from the source tree
        pass
    return [sys.executable, "-m", f"halfev_ros.nodes.{node}"]


PR_SET_PDEATHSIG = 1  # prctl(2) option: a signal for this process when its parent dies


def _end_with_the_launcher():
    """Run in the node's process before its exec: SIGTERM when the launcher dies (Linux).

    The nodes have process groups of their own, so a launcher killed outright would
    otherwise leave its graph running, and that graph would block the next one in the
    same domain and namespace."""
    # not Linux: the teardown paths still stop the nodes
    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGTERM)


def start_process(argv: Sequence[str], **popen_kwargs: Any) -> subprocess.Popen:
    """Start ``argv`` in a process group of its own (the launcher alone takes the terminal's
    Ctrl-C and passes the stop on), ended when the launcher dies."""
    popen_kwargs.setdefault("process_group", 0)
    popen_kwargs.setdefault("preexec_fn", _end_with_the_launcher)
    return subprocess.Popen(list(argv), **popen_kwargs)


def start_node(node: str, ns: str, params_file: str, **popen_kwargs: Any) -> subprocess.Popen:
    """Start ``node`` in namespace ``ns`` with its parameters from ``params_file``
    (:func:`start_process`)."""
    args = ["--ros-args", "-r", f"__ns:={ns}", "--params-file", params_file]
    return start_process(executable(node) + args, **popen_kwargs)


def start_graph(tmp: str, vehicles: Sequence[tuple[str, Mapping[str, Mapping[str, Any]]]],
                record_params: Iterable[tuple[str, Mapping[str, Any]]] | None = (),
                should_stop: Callable[[], bool] | None = None,
                external: ExternalNodes | None = None) -> list[tuple[str, subprocess.Popen]]:
    """Start the recorders, then every vehicle's nodes, with params files in ``tmp``, and
    bring the nodes up (:func:`bring_up`).

    ``vehicles``: [(namespace, node_parameters)], ``record_params``:
    [(namespace, recorder_parameters)]; ``should_stop()`` True interrupts the bring-up
    (KeyboardInterrupt). Returns [(fully qualified node name, Popen)],
    appended as they start: on an exception the caller's list is lost, so the
    processes started so far are stopped here before it propagates (BringUpError
    when a node refused a transition or died). ``external``: a
    :class:`halfev_ros.graph.external.ExternalNodes` waited for before the bring-up.
    """
    procs: list[tuple[str, subprocess.Popen]] = []
    try:
        for i, (ns, rp) in enumerate(record_params or ()):
            path = os.path.join(tmp, f"recorder_{i}.yaml")
            write_params_file(path, ns, {"recorder": rp})
            procs.append((node_fqn(ns, "recorder"), start_node("recorder", ns, path)))
        for i, (ns, params) in enumerate(vehicles):
            path = os.path.join(tmp, f"vehicle_{i}.yaml")
            write_params_file(path, ns, params)
            for node in graph_nodes(params)[::-1]:  # plant last: its subscribers are up first
                procs.append((node_fqn(ns, node), start_node(node, ns, path)))
        bring_up(procs, vehicles, should_stop, external)
    except BaseException:
        stop_graph(procs)
        raise
    return procs


def bring_up(procs: Sequence[tuple[str, subprocess.Popen]],
             vehicles: Iterable[tuple[str, Mapping[str, Mapping[str, Any]]]],
             should_stop: Callable[[], bool] | None = None,
             external: ExternalNodes | None = None) -> None:
    """Configure and activate the managed node processes of ``procs`` through their lifecycle
    services (the recorders are plain nodes, subscribed from their start); the user's
    managed nodes of ``external`` (configured by its wait) are activated in their role's
    place."""
    managed = [label for label, _ in procs if not _is_recorder(label)]
    timeout = max([60.0] + [float(v) for _, params in vehicles for section in params.values()
                            for k, v in section.items() if k == "activate_timeout"])

    def check():
        if should_stop is not None and should_stop():
            raise KeyboardInterrupt
        dead = [(label, p.returncode) for label, p in procs if p.poll() is not None]
        if dead:
            error = BringUpError(_blame("node(s) died while starting: " + ", ".join(
                f"{lb} (exit {c})" for lb, c in dead), procs), "start")
            error.exit_code = max(2 if c == 2 else 1 for _, c in dead)
            raise error

    if external:
        external.wait(check)
    roles = dict(external.managed) if external else {}
    manager = LifecycleManager(managed + list(roles))
    try:
        manager.wait_for_services(check=check)
        manager.bring_up(managed, timeout, check, roles)
    finally:
        manager.close()


def _is_recorder(label):
    return label.rsplit("/", 1)[-1] == "recorder"


def stop_graph(procs: Sequence[tuple[str, subprocess.Popen]], grace: float = STOP_GRACE) -> None:
    """The one teardown of a graph ``[(label, Popen)]``: every node but the recorders, then
    the recorders, so each bag is closed after the last message reached it."""
    stop_processes([p for label, p in procs if not _is_recorder(label)], grace)
    stop_processes([p for label, p in procs if _is_recorder(label)], grace)


def stop_processes(procs: Sequence[subprocess.Popen], grace: float = STOP_GRACE) -> None:
    """SIGINT (a clean ROS shutdown) to every live process, then wait up to ``grace`` [s]
    for all of them together; kill what has not exited by then."""
    for p in procs:
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
    deadline = time.monotonic() + grace
    for p in procs:
        try:
            p.wait(timeout=max(deadline - time.monotonic(), 0.1))
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


def _is_plant(label):
    return label.endswith("/plant")


def _stopped(procs):
    """Labels of the live processes the kernel holds stopped (SIGSTOP, a debugger): a node
    that failed waiting for a reader names the topic, this names the reader's process."""
    out = []
    for label, p in procs:
        try:
            with open(f"/proc/{p.pid}/stat", encoding="ascii") as fh:
                state = fh.read().rsplit(")", 1)[1].split()[0]
        except (OSError, IndexError):
            continue   # gone, or no /proc here
        if p.poll() is None and state in ("T", "t"):
            out.append(label)
    return out


def _blame(message, procs):
    stopped = _stopped(procs)
    if stopped:   # the cause comes first: the others failed waiting for it
        message = ("stalled (stopped, not running): " + ", ".join(stopped) + "; then "
                   + message)
    return message


def _check(procs, record):
    """(exit status, message) once the run is over, else None."""
    dead = [(label, p.returncode) for label, p in procs
            if p.poll() is not None and not _is_plant(label)]
    if dead:
        code = max(2 if c == 2 else 1 for _, c in dead)  # 2: a user error such as storage
        return code, _blame("node(s) died: " + ", ".join(f"{lb} (exit {c})" for lb, c in dead),
                            procs)
    plants = [(label, p) for label, p in procs if _is_plant(label)]
    bad = [(label, p.returncode) for label, p in plants if p.poll() not in (None, 0)]
    if bad:
        return 1, _blame("plant failed: " + ", ".join(f"{lb} (exit {c})" for lb, c in bad),
                         procs)
    if all(p.poll() == 0 for _, p in plants):
        if record:
            time.sleep(RECORDER_DRAIN)
        return 0, "run complete"
    return None


def run_processes(vehicles: Sequence[tuple[str, Mapping[str, Mapping[str, Any]]]],
                  record_params: Sequence[tuple[str, Mapping[str, Any]]] | None, tty: bool,
                  wall_limit: float | None = None, progress: Callable[[], str] | None = None,
                  external: ExternalNodes | None = None, lines: ProgressLines | None = None,
                  poll: Callable[[], object] | None = None) -> tuple[int, str]:
    """One process per node until every plant completed or a signal asks to stop.
    Returns (exit status, message); 130 (:data:`EXIT_INTERRUPTED`) when interrupted.

    ``tty``: write a progress line to stderr, ``progress()`` -> text to show in it (e.g.
    the sim time); ``wall_limit`` [s] of wall time; ``lines``
    (:class:`halfev_ros.graph.progress.ProgressLines`, not on a terminal): that text as a
    line every 10 s. ``poll()`` is called every :data:`POLL_PERIOD` (e.g. a monitor that
    takes the nodes' statuses while their publishers are still in the graph).
    """
    tmp = tempfile.mkdtemp(prefix="halfev_launch_")
    procs: list[tuple[str, subprocess.Popen]] = []
    with StopOnSignal() as stop:
        try:
            try:
                procs = start_graph(tmp, vehicles, record_params,
                                    lambda: stop.requested is not None, external)
            except UserError as exc:   # refused at start (a transition, the user's node):
                # the recorders are stopped, no run in their bags
                notes = discard_refused_bags(record_params, str(exc))
                return exc.exit_code, "\n".join([str(exc)] + notes)
            t0 = time.monotonic()
            while stop.requested is None:
                time.sleep(POLL_PERIOD)
                if poll is not None:
                    poll()
                outcome = _check(procs, bool(record_params))
                if outcome is not None:
                    return outcome
                if wall_limit is not None and time.monotonic() - t0 > wall_limit:
                    return 1, f"no completion within {wall_limit} s of wall time"
                if lines is not None and lines.due():
                    lines.write(progress() if progress is not None else "running")
                if tty:
                    extra = progress() if progress is not None else "running "
                    sys.stderr.write(f"\r{extra}{time.monotonic() - t0:7.1f} s wall ")
                    sys.stderr.flush()
            return EXIT_INTERRUPTED, _interrupted_message(stop.requested, record_params)
        except KeyboardInterrupt:  # a signal handler of the caller's
            return EXIT_INTERRUPTED, _interrupted_message(signal.SIGINT, record_params)
        finally:
            stop_graph(procs)
            shutil.rmtree(tmp, ignore_errors=True)


def _interrupted_message(signum, record):
    name = signal.Signals(signum).name
    return (f"interrupted ({name}): the graph is stopped"
            + (", the bag is closed" if record else ""))
