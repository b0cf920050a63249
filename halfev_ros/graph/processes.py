"""The graph with one process per node, each started the way ``ros2 run`` starts it.

``halfev-launch --processes`` runs :func:`run_processes`; ``halfev-soak`` and
``halfev-bench`` start the same processes (:func:`start_graph`) and stop them
with the one teardown, :func:`stop_processes`.
"""

import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time

from halfev_ros.graph.params import GRAPH_NODES, node_fqn, write_params_file

# Plant settle time [s] after its graph is connected: other processes' writers may match
# a moment after this one's (node_parameters' start_delay for a run with processes).
PROCESS_START_DELAY = 1.0
# How often run_processes looks at its children [s].
POLL_PERIOD = 0.2
# Time the recorders get after the plants finished, for the messages still in flight [s].
RECORDER_DRAIN = 1.0
# Time a node process gets to shut down cleanly after SIGINT before it is killed [s].
STOP_GRACE = 10.0
# Exit status of a run stopped by Ctrl-C (128 + SIGINT, as a shell reports it).
EXIT_INTERRUPTED = 130


def executable(node):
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


def start_node(node, ns, params_file, **popen_kwargs):
    """Start ``node`` in namespace ``ns`` with its parameters from ``params_file``."""
    args = ["--ros-args", "-r", f"__ns:={ns}", "--params-file", params_file]
    return subprocess.Popen(executable(node) + args, **popen_kwargs)


def start_graph(tmp, vehicles, record_params=()):
    """Start the recorders, then every vehicle's nodes, with params files in ``tmp``.

    ``vehicles``: [(namespace, node_parameters)], ``record_params``:
    [(namespace, recorder_parameters)]. Returns [(fully qualified node name, Popen)],
    appended as they start: on an exception the caller's list is lost, so the
    processes started so far are stopped here before it propagates.
    """
    procs = []
    try:
        for i, (ns, rp) in enumerate(record_params or ()):
            path = os.path.join(tmp, f"recorder_{i}.yaml")
            write_params_file(path, ns, {"recorder": rp})
            procs.append((node_fqn(ns, "recorder"), start_node("recorder", ns, path)))
        for i, (ns, params) in enumerate(vehicles):
            path = os.path.join(tmp, f"vehicle_{i}.yaml")
            write_params_file(path, ns, params)
            for node in GRAPH_NODES[::-1]:  # plant last: its subscribers are up first
                procs.append((node_fqn(ns, node), start_node(node, ns, path)))
    except BaseException:
        stop_processes([p for _, p in procs])
        raise
    return procs


def stop_processes(procs, grace=STOP_GRACE):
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


def _check(procs, record):
    """(exit status, message) once the run is over, else None."""
    dead = [(label, p.returncode) for label, p in procs
            if p.poll() is not None and not _is_plant(label)]
    if dead:
        return 1, "node(s) died: " + ", ".join(f"{lb} (exit {c})" for lb, c in dead)
    plants = [(label, p) for label, p in procs if _is_plant(label)]
    bad = [(label, p.returncode) for label, p in plants if p.poll() not in (None, 0)]
    if bad:
        return 1, "plant failed: " + ", ".join(f"{lb} (exit {c})" for lb, c in bad)
    if all(p.poll() == 0 for _, p in plants):
        if record:
            time.sleep(RECORDER_DRAIN)
        return 0, "run complete"
    return None


def run_processes(vehicles, record_params, tty, wall_limit=None):
    """One process per node until every plant completed. Returns (exit status, message).

    ``tty``: write a progress line to stderr; ``wall_limit`` [s] of wall time.
    """
    tmp = tempfile.mkdtemp(prefix="halfev_launch_")
    procs = []
    try:
        procs = start_graph(tmp, vehicles, record_params)
        t0 = time.monotonic()
        while True:
            time.sleep(POLL_PERIOD)
            outcome = _check(procs, bool(record_params))
            if outcome is not None:
                return outcome
            if wall_limit is not None and time.monotonic() - t0 > wall_limit:
                return 1, f"no completion within {wall_limit} s of wall time"
            if tty:
                sys.stderr.write(f"\rrunning {time.monotonic() - t0:6.1f} s wall ")
                sys.stderr.flush()
    except KeyboardInterrupt:
        return EXIT_INTERRUPTED, "interrupted"
    finally:
        stop_processes([p for _, p in procs])
        shutil.rmtree(tmp, ignore_errors=True)
