"""``halfev-launch``: start the whole node graph, in one process or one process per node.

    halfev-launch --scenario paper_2022 [--vehicle half_ev] [--mode lockstep|paced]
                  [--rate X] [--processes] [--namespace car1 ...] [--duration S]
                  [--params FILE] [--record DIR]

Default: every node in one process on one EventsExecutor (fastest).
``--processes``: each node its own process started the way ``ros2 run``
starts it (``<prefix>/lib/halfev_ros/<node> --ros-args ...``), so the graph can
spread over cores or hosts. Several ``--namespace`` values run several
vehicles side by side; each has its own topics, the first one's plant
publishes ``/clock``. Unless the user chose a discovery range,
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` keeps DDS on this machine.

Exit status: 0 when every plant completed its run, 1 when a node failed or
died (the message names it), 2 for bad input.
"""

import argparse
import math
import os
import signal
import sys

from halfev_ros.config.params import ConfigError, load_config, parse_set
from halfev_ros.config.scenario import Scenario
from halfev_ros.graph.inprocess import InProcessGraph
from halfev_ros.graph.inputs import inputs_from_bag
from halfev_ros.graph.params import node_parameters, recorder_parameters
from halfev_ros.graph.processes import EXIT_INTERRUPTED, PROCESS_START_DELAY, run_processes
from halfev_ros.model.plant.kernel import Y_V
from halfev_ros.rosenv import apply_safe_defaults

PROG = "halfev-launch"
MPS_TO_KMH = 3.6


def parse_args(argv):
    ap = argparse.ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", default="paper_2022")
    ap.add_argument("--vehicle", default=None,
                    help="vehicle name in config/ or a YAML path (default: the scenario's)")
    ap.add_argument("--mode", choices=("lockstep", "paced"), default="lockstep")
    ap.add_argument("--rate", type=float, default=1.0,
                    help="paced mode: sim seconds per wall second")
    ap.add_argument("--processes", action="store_true", help="each node in its own process")
    ap.add_argument("--namespace", action="append",
                    help="vehicle namespace (repeat for several vehicles)")
    ap.add_argument("--vehicles", type=int, default=0, help="N vehicles in namespaces car1..carN")
    ap.add_argument("--duration", type=float, default=None,
                    help="sim time [s] (default: the scenario's)")
    ap.add_argument("--params", action="append", help="extra params file(s) in params-file shape")
    ap.add_argument("--set", action="append", metavar="NODE.KEY=VALUE",
                    help="override one parameter")
    ap.add_argument("--record", default=None, metavar="DIR", help="record an MCAP bag into DIR")
    ap.add_argument("--compression", choices=("zstd", "lz4", "none"), default="zstd")
    ap.add_argument("--wall-limit", type=float, default=None,
                    help="give up after this many wall seconds")
    ap.add_argument("--inputs-from", default=None, metavar="BAG",
                    help="re-run a recorded drive: the scenario and parameters stored in BAG, "
                         "the driver replaying its recorded speed_ref (combine with --set to try "
                         "other gains)")
    return ap.parse_args(argv)


def check_args(args):
    if not args.rate > 0 or not math.isfinite(args.rate):
        raise ConfigError(f"--rate must be a positive number, got {args.rate}")
    if args.duration is not None and not args.duration > 0:
        raise ConfigError(f"--duration must be > 0 s, got {args.duration}")
    if args.vehicles < 0:
        raise ConfigError(f"--vehicles must be >= 0, got {args.vehicles}")


def load_inputs(args):
    """(config, scenario) of the run: from a recorded bag or from the named files."""
    if args.inputs_from:
        return inputs_from_bag(args.inputs_from, parse_set(args.set), args.params or ())
    scenario = Scenario.load(args.scenario)
    config = load_config(args.vehicle or scenario.vehicle, parse_set(args.set), args.params or ())
    return config, scenario


def build_vehicles(args, config, scenario):
    """[(namespace, node parameters)] of every vehicle; the first one publishes /clock."""
    names = args.namespace or [""]
    if args.vehicles:
        names = [f"car{i + 1}" for i in range(args.vehicles)]
    ref_bag = os.path.abspath(args.inputs_from) if args.inputs_from else ""
    vehicles = []
    for i, name in enumerate(names):
        ns = "/" + name.strip("/") if name.strip("/") else "/"
        vehicles.append((ns, node_parameters(
            config, scenario, args.mode, args.duration or 0.0, args.rate, bool(args.record),
            publish_clock=(i == 0), start_delay=PROCESS_START_DELAY if args.processes else 0.0,
            reference_bag=ref_bag)))
    return vehicles


def record_plan(args, config, scenario, vehicles):
    """[(namespace, recorder parameters)]: one bag per vehicle, in a subdirectory when several."""
    if not args.record:
        return []
    plans = []
    for ns, _ in vehicles:
        sub = ns.strip("/")
        out = args.record if len(vehicles) == 1 else os.path.join(args.record, sub)
        if len(vehicles) > 1:
            os.makedirs(args.record, exist_ok=True)
        if os.path.exists(out) and os.listdir(out):
            raise ConfigError(f"--record {out!r}: exists and is not empty; choose a new directory")
        plans.append((ns, recorder_parameters(config, scenario, out, args.compression)))
    return plans


def progress_line(plants, wall):
    """One stderr line over itself: every plant's sim time and speed, and the RTF."""
    parts = []
    for p in plants:
        ns = p.get_namespace()
        t = p.plant.time
        v = p.plant.y[Y_V] * MPS_TO_KMH
        vref = p.scenario.speed_ref(t) * MPS_TO_KMH
        parts.append(f"{ns if ns != '/' else ''} t {t:7.3f} s  v {v:6.2f} km/h (ref {vref:6.2f})")
    rtf = plants[0].plant.time / wall if wall > 0 else 0.0
    sys.stderr.write("\r" + " | ".join(parts) + f"  RTF {rtf:5.3f}x ")
    sys.stderr.flush()


def launch_processes(vehicles, recs, tty, wall_limit):
    code, message = run_processes(vehicles, recs, tty, wall_limit)
    if tty:
        sys.stderr.write("\n")
    print(f"{PROG}: {message}", file=sys.stderr if code else sys.stdout)
    return code


def report_graph(graph, failed):
    """Exit status and the closing lines of an in-process run."""
    if graph.stop_requested:
        print(f"{PROG}: interrupted, shutting down (the log is closed)", file=sys.stderr)
        return EXIT_INTERRUPTED
    if failed:
        for node in failed:
            print(f"{PROG}: node {node.get_fully_qualified_name()} failed: {node.failure}",
                  file=sys.stderr)
        return 1
    for p in graph.plants:
        print(f"{PROG}: {p.get_namespace()} plant completed {p.plant.time:.3f} s of sim time")
    return 0


def launch_in_process(vehicles, recs, tty, wall_limit):
    graph = None
    previous = {}

    # SIGINT/SIGTERM only set a flag, so no callback (e.g. the recorder's bag write)
    # is interrupted half-way; before the graph exists they interrupt as usual
    def request_stop(signum, frame):
        if graph is None:
            raise KeyboardInterrupt
        graph.request_stop()

    for sig in (signal.SIGINT, signal.SIGTERM):
        previous[sig] = signal.signal(sig, request_stop)
    try:
        graph = InProcessGraph(vehicles, recs)
        failed = graph.spin(progress_line if tty else None, wall_limit)
        if tty:
            sys.stderr.write("\n")
        return report_graph(graph, failed)
    except KeyboardInterrupt:
        print(f"\n{PROG}: interrupted, shutting down", file=sys.stderr)
        return EXIT_INTERRUPTED
    except ConfigError as exc:
        print(f"{PROG}: {exc}", file=sys.stderr)
        return ConfigError.exit_code
    except TimeoutError as exc:
        print(f"{PROG}: {exc}", file=sys.stderr)
        return 1
    finally:
        if graph is not None:
            graph.shutdown()
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def main(argv=None):
    args = parse_args(argv)
    apply_safe_defaults()
    try:
        check_args(args)
        config, scenario = load_inputs(args)
        vehicles = build_vehicles(args, config, scenario)
        recs = record_plan(args, config, scenario, vehicles)
    except ConfigError as exc:
        print(f"{PROG}: {exc}", file=sys.stderr)
        return ConfigError.exit_code
    tty = sys.stderr.isatty()
    if args.processes:
        return launch_processes(vehicles, recs, tty, args.wall_limit)
    return launch_in_process(vehicles, recs, tty, args.wall_limit)


if __name__ == "__main__":
    sys.exit(main())
