# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""``halfev-bench``: throughput of the node graph measured against the bare middleware limit.

    halfev-bench [--quick] [--repeats N] [--scenario NAME] [--vehicle NAME] ...
    halfev-bench --write-params FILE [--namespace /car1] [--scenario NAME] [--record]

All figures come from one run on one machine, medians over ``--repeats``, in nine
sections (bare limit, graph in one process, one process per node, offline runner,
memory, scaling, sweep, test API start-up, command-line tools), then one ``name:
value`` line per figure and PASS/MISS against the targets. Exit status: 0 every
measurement ran (targets met or not), 1 a measurement failed, 2 bad input. Every
process started here keeps DDS on this host unless the user chose a range, logs to a
temporary ``ROS_HOME`` and uses ``ROS_DOMAIN_ID`` from the environment or one derived
from the process id.
Sections: docs/tools.md ("halfev-bench"); every figure: docs/performance.md.
"""

import argparse
import math
import sys
import time
from collections.abc import Callable, Sequence

from halfev_ros.config.params import ConfigError
from halfev_ros.procexit import collect_once_at_exit
from halfev_ros.tools.bench.common import (
    EXIT_INTERRUPTED,
    PROG,
    STANDINS,
    load_inputs,
    prepare_environment,
)
from halfev_ros.tools.bench.report import Report, print_report
from halfev_ros.tools.output import quiet_broken_pipe


def bench(args: argparse.Namespace) -> int:
    """The whole benchmark: measure, then print the report. Returns the exit status."""
    from halfev_ros.tools.bench.measure import measure, settings
    s = settings(args)
    rep = Report()
    t_begin = time.monotonic()
    _, scenario = load_inputs(args.scenario, args.vehicle)  # bad names fail before anything runs
    m = measure(rep, s, args, scenario)
    print_report(rep, s, m, t_begin)
    return 1 if rep.errors else 0


def write_params(args: argparse.Namespace) -> int:
    """``--write-params FILE``: the params file of one vehicle's graph, for node-by-node starts."""
    from halfev_ros.graph.params import node_parameters, write_params_file
    from halfev_ros.graph.processes import PROCESS_START_DELAY
    config, scenario = load_inputs(args.scenario, args.vehicle)
    ns = "/" + args.namespace.strip("/") if args.namespace.strip("/") else "/"
    params = node_parameters(config, scenario, "lockstep", args.duration or 0.0,
                             record=args.record, start_delay=PROCESS_START_DELAY,
                             managed=False)   # started node by node: each brings itself up
    write_params_file(args.write_params, ns, params)
    print(f"{PROG}: wrote {args.write_params} for namespace {ns}")
    return 0


def _positive(kind: type[int] | type[float]) -> Callable[[str], float]:
    def parse(text: str) -> float:
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a {kind.__name__}, got {text!r}") from None
        if not value > 0 or (kind is float and not math.isfinite(value)):
            raise argparse.ArgumentTypeError(f"must be > 0, got {text!r}")
        return value
    return parse


def _add_run_size_options(ap: argparse.ArgumentParser) -> None:
    ap.add_argument("--quick", action="store_true",
                    help="short runs, 1 repeat, fewer scale points (< 1 min)")
    ap.add_argument("--repeats", type=_positive(int), default=None,
                    help="runs per figure, median reported (default 3, --quick 1)")
    ap.add_argument("--scenario", default="paper_2022",
                    help="scenario of the graph and offline runs")
    ap.add_argument("--vehicle", default=None,
                    help="vehicle name or YAML path (default: the scenario's)")
    ap.add_argument("--sim-time", type=_positive(float), default=None,
                    help="sim seconds per in-process graph run (default 2.0, --quick 0.2)")
    ap.add_argument("--process-time", type=_positive(float), default=None,
                    help="sim seconds of a multi-process run (default 1.5, --quick 0.4)")
    ap.add_argument("--process-method", choices=("single", "diff"), default=None,
                    help="multi-process timing: one run's plant wall time, or a long minus a "
                         "short run (default diff, --quick single)")
    ap.add_argument("--bare-ticks", type=_positive(int), default=None,
                    help="ticks per bare in-process run (default 30000, --quick 3000; half of it "
                         "per process)")
    ap.add_argument("--offline-time", type=_positive(float), default=None,
                    help="sim seconds per offline run (default: the whole scenario, --quick 5)")
    ap.add_argument("--rates", type=_positive(float), nargs="+", default=None, metavar="HZ",
                    help="current-loop rates of the scaling section (default 2000 5000 10000 "
                         "20000)")
    ap.add_argument("--vehicles", type=_positive(int), nargs="+", default=None, metavar="N",
                    help="vehicle counts of the scaling section (default 1 2 4)")
    ap.add_argument("--scale-ticks", type=_positive(int), default=None,
                    help="ticks per scaling run (default 10000, --quick 2000)")
    ap.add_argument("--sweep", action="store_true",
                    help="also measure sweep throughput with --quick (the full run always does)")
    ap.add_argument("--commands", action="store_true",
                    help="also time halfev-sim and halfev-report on the scenario with --quick "
                         "(the full run always does)")
    ap.add_argument("--wall-limit", type=_positive(float), default=300.0,
                    help="give up on one run after this many wall seconds")


def _add_role_options(ap: argparse.ArgumentParser) -> None:
    ap.add_argument("--write-params", metavar="FILE", default=None,
                    help="write the params file of one vehicle's graph (for ros2 run style "
                         "starts) and exit")
    ap.add_argument("--namespace", default="/car1",
                    help="with --write-params: the vehicle namespace")
    ap.add_argument("--duration", type=_positive(float), default=None,
                    help="with --write-params: sim seconds (default: the scenario's)")
    ap.add_argument("--record", action="store_true",
                    help="with --write-params: the plant waits for a recorder on every topic")
    ap.add_argument("--role", choices=("inproc", "vehicle", "standin", "controllers"),
                    help="run one part of the benchmark; 'controllers' runs driver, speed_pi, "
                         "current_pi and commutation in one process, node arguments after "
                         "--ros-args (the others are internal)")
    # internal: arguments of the benchmark's child processes
    ap.add_argument("--spec", help=argparse.SUPPRESS)
    ap.add_argument("--node", choices=STANDINS, help=argparse.SUPPRESS)
    ap.add_argument("--ticks", type=int, default=1000, help=argparse.SUPPRESS)
    ap.add_argument("--warmup", type=int, default=0, help=argparse.SUPPRESS)
    ap.add_argument("--ratio", type=int, default=10, help=argparse.SUPPRESS)
    ap.add_argument("--settle", type=float, default=0.0, help=argparse.SUPPRESS)


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``halfev-bench`` (and of its child processes' roles)."""
    ap = argparse.ArgumentParser(prog=PROG, description=(__doc__ or "").split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter,
                                 epilog="Figures and targets are explained in "
                                        "docs/performance.md.")
    _add_run_size_options(ap)
    _add_role_options(ap)
    return ap


def run_role(args: argparse.Namespace, ros_args: Sequence[str]) -> int:
    """One part of the benchmark in this process (a child the benchmark started).

    Each role imports only what it runs: a stand-in process starts without the model.
    """
    if args.role == "inproc":
        from halfev_ros.tools.bench.graphcases import role_inproc
        return role_inproc(args)
    if args.role == "vehicle":
        from halfev_ros.tools.bench.graphcases import role_vehicle
        return role_vehicle(args)
    if args.role == "standin":
        from halfev_ros.tools.bench.bare import role_standin
        return role_standin(args)
    from halfev_ros.tools.bench.multiprocess import role_controllers
    return role_controllers(args, ros_args)


@quiet_broken_pipe
def main(argv: Sequence[str] | None = None) -> int:
    """Run ``halfev-bench``; the exit status: 0 ok, 1 a measurement failed, 2 bad input."""
    collect_once_at_exit()
    argv = list(sys.argv[1:] if argv is None else argv)
    ros_args: list[str] = []
    if "--ros-args" in argv:  # the controllers role takes node arguments like any ROS executable
        i = argv.index("--ros-args")
        argv, ros_args = argv[:i], argv[i:]
    ap = build_parser()
    args = ap.parse_args(argv)
    if ros_args and args.role != "controllers":
        ap.error("--ros-args is only taken by the controllers role")
    try:
        prepare_environment()
    except ValueError as exc:
        print(f"{PROG}: {exc}", file=sys.stderr)
        return ConfigError.exit_code
    if args.role:
        return run_role(args, ros_args)
    try:
        if args.write_params:
            return write_params(args)
        return bench(args)
    except ConfigError as exc:
        print(f"{PROG}: {exc}", file=sys.stderr)
        return ConfigError.exit_code
    except KeyboardInterrupt:
        print(f"\n{PROG}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
