# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""``halfev-launch``: start the whole node graph, in one process or one process per node.

    halfev-launch --scenario paper_2022 [--vehicle half_ev] [--mode lockstep|paced]
                  [--rate X] [--processes] [--namespace car1 ...] [--duration S]
                  [--params FILE] [--record DIR] [--external ROLE[,ROLE...]] ...

Default: a vehicle's nodes in one process on one EventsExecutor, several vehicles each in
a process of its own (``--one-process``: all in this one; the first one's plant publishes
``/clock``); ``--processes``: each node its own process, as ``ros2 run`` starts it.
Invariants: DDS stays on this host unless the user chose a discovery range; a stop
(Ctrl-C, SIGINT, SIGTERM) goes through the one teardown of ``graph.processes`` (nodes
first, recorders last, the bags closed). Exit status: 0 every plant completed, 1 a node
failed or died, 2 bad input, 130 interrupted. Every option, progress,
``--external``/``--check`` and ``--write-params``: docs/tools.md ("halfev-launch").
"""

import argparse
import os
import re
import sys
import time
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import yaml

from halfev_ros import contract
from halfev_ros.config.params import ConfigError, parse_set
from halfev_ros.errors import UserError
from halfev_ros.graph import refused as refusal
from halfev_ros.graph.changes import describe, recorded_changes
from halfev_ros.graph.external import DEFAULT_TIMEOUT as DEFAULT_EXTERNAL_TIMEOUT
from halfev_ros.graph.external import ExternalNodes
from halfev_ros.graph.foxglove import start_live_view
from halfev_ros.graph.inprocess_view import InProcessView
from halfev_ros.graph.inputs import inputs_from_bag
from halfev_ros.graph.namespace_lock import NamespaceLock
from halfev_ros.graph.params import graph_nodes, node_fqn, node_parameters, recorder_parameters
from halfev_ros.graph.processes import (
    EXIT_INTERRUPTED,
    PROCESS_START_DELAY,
    run_processes,
)
from halfev_ros.graph.progress import PlantProgress, ProgressLines
from halfev_ros.graph.summary import format_bag_summary
from halfev_ros.io import bag
from halfev_ros.io.foxglove import DEFAULT_ADDRESS, parse_address
from halfev_ros.nodes.foxglove_bridge import DEFAULT_CURRENT_RATE
from halfev_ros.procexit import collect_once_at_exit
from halfev_ros.rosenv import apply_safe_defaults
from halfev_ros.tools.launch.inprocess import (
    PROG,
    Change,
    Recorders,
    Vehicles,
    launch_in_process,
)
from halfev_ros.tools.launch.vehicles import launch_vehicle_processes, one_process_reason
from halfev_ros.tools.runargs import (
    MAX_NAMESPACE_CHARS,
    RATE_MAX,
    RATE_MIN,
    ToolParser,
    check_duration,
    check_positive,
    check_range,
    fail,
    load_run_inputs,
)

if TYPE_CHECKING:
    from halfev_ros.config.params import Config
    from halfev_ros.config.scenario import Scenario
    from halfev_ros.graph.foxglove import BridgeProcess

DEFAULT_SCENARIO = "paper_2022"
DEFAULT_RATE = 1.0
# A ROS namespace: /-separated names of letters, digits and _, none starting with a digit.
_NAMESPACE = re.compile(r"^(/[A-Za-z_][A-Za-z0-9_]*)+$")
# A --duration this much [s] beyond the recorded references still fits (rounding of ticks).
RECORDED_SLACK = 1e-9
# The plant's wait for a tick's gates [s] with nodes of the user's in the graph.
EXTERNAL_COMMAND_TIMEOUT = 15.0


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    """The options of ``halfev-launch`` (see ``--help``)."""
    ap = ToolParser(prog=PROG, description=(__doc__ or "").split("\n\n")[0])
    ap.add_argument("--scenario", default=None,
                    help=f"scenario name in config/scenarios or a YAML path (default "
                         f"{DEFAULT_SCENARIO}; with --inputs-from: the recorded one)")
    ap.add_argument("--vehicle", default=None,
                    help="vehicle name in config/ or a YAML path (default: the scenario's)")
    ap.add_argument("--mode", choices=("lockstep", "paced"), default="lockstep",
                    help="lockstep (deterministic, as fast as it goes) or paced (wall clock); "
                         "default lockstep")
    ap.add_argument("--rate", type=float, default=None,
                    help="paced mode only: sim seconds per wall second "
                         f"(default {DEFAULT_RATE:g})")
    ap.add_argument("--processes", action="store_true", help="each node in its own process")
    ap.add_argument("--one-process", action="store_true",
                    help="several vehicles: all in this process on one executor (default: "
                         "each vehicle in a process of its own, so they use several cores)")
    ap.add_argument("--namespace", action="append",
                    help="vehicle namespace (repeat for several vehicles)")
    ap.add_argument("--vehicles", type=int, default=None,
                    help="N >= 1 vehicles in namespaces car1..carN (instead of --namespace)")
    ap.add_argument("--duration", type=float, default=None,
                    help="sim time [s] (default: the scenario's)")
    ap.add_argument("--params", action="append", help="extra params file(s) in params-file shape")
    ap.add_argument("--set", action="append", metavar="NODE.KEY=VALUE",
                    help="override one parameter")
    ap.add_argument("--record", default=None, metavar="DIR",
                    help="record an MCAP bag into DIR (several vehicles: one bag per vehicle "
                         "in DIR/<namespace>)")
    ap.add_argument("--compression", choices=("zstd", "lz4", "none"), default="zstd")
    ap.add_argument("--wall-limit", type=float, default=None,
                    help="give up after this many wall seconds")
    ap.add_argument("--inputs-from", default=None, metavar="BAG",
                    help="re-run a recorded drive: the scenario and parameters stored in BAG, "
                         "the driver replaying its recorded speed_ref (combine with --set to try "
                         "other gains)")
    ap.add_argument("--external", default=None, metavar="ROLE[,ROLE...]",
                    help="leave these roles' nodes out and wait for nodes of yours in their "
                         f"place (roles: {', '.join(contract.ROLE_NAMES)}; docs/roles.md)")
    ap.add_argument("--external-timeout", type=float, default=DEFAULT_EXTERNAL_TIMEOUT,
                    metavar="S", help="longest wait for your node(s) to appear, s (default "
                                      f"{DEFAULT_EXTERNAL_TIMEOUT:g})")
    ap.add_argument("--check", action="store_true",
                    help="with --external ROLE: drive your node alone with a short scripted "
                         "run and print a conformance report (no plant, no bag)")
    ap.add_argument("--write-params", default=None, metavar="FILE",
                    help="write the params file of the graph's nodes (for starting them by "
                         "hand, each with autostart; with --external: the plant expects your "
                         "node) and exit")
    ap.add_argument("--quiet", action="store_true",
                    help="no progress output (on a terminal: the line over itself; otherwise "
                         "one line every 10 s of wall time with the sim time and RTF)")
    ap.add_argument("--foxglove", nargs="?", const=DEFAULT_ADDRESS, default=None,
                    metavar="[HOST:]PORT",
                    help=f"serve the running graph to Foxglove (default {DEFAULT_ADDRESS}; "
                         "loopback only; docs/foxglove.md)")
    ap.add_argument("--foxglove-current-rate", type=float, default=DEFAULT_CURRENT_RATE,
                    metavar="HZ", help="current-loop messages served per second (default "
                                       f"{DEFAULT_CURRENT_RATE:g})")
    return ap.parse_args(argv)


def external_roles(args: argparse.Namespace) -> tuple[str, ...]:
    """The roles of ``--external`` (checked against the contract), as a tuple."""
    if args.external is None:
        return ()
    roles = tuple(r.strip() for r in args.external.split(",") if r.strip())
    unknown = [r for r in roles if r not in contract.ROLES]
    if unknown or not roles:
        raise ConfigError(f"--external {args.external!r}: unknown role(s) "
                          f"{', '.join(unknown) or '(none given)'}; roles: "
                          f"{', '.join(contract.ROLE_NAMES)}")
    if len(set(roles)) != len(roles):
        raise ConfigError(f"--external {args.external!r}: a role is given twice")
    return roles


# s the plant waits once its graph is connected when the Foxglove bridge runs: the
# bridge's best-effort readers are not part of the start handshake, and DDS discovery
# matches them some seconds after the graph's writers appear (wall time only: the run's
# trajectory is the same)
FOXGLOVE_SETTLE_S = 3.0


def foxglove_settle(args: argparse.Namespace, vehicles: Vehicles) -> None:
    """With ``--foxglove``: the plants start :data:`FOXGLOVE_SETTLE_S` after connecting."""
    if args.foxglove is not None:
        for _, params in vehicles:
            params["plant"]["start_delay"] = max(params["plant"]["start_delay"],
                                                 FOXGLOVE_SETTLE_S)


def start_foxglove(args: argparse.Namespace) -> "BridgeProcess | InProcessView | None":
    """The Foxglove live view of ``--foxglove`` (None without the option): with
    ``--processes`` a bridge process reading the graph; in one process a view fed by the
    nodes' publish calls (no DDS reader of a tick topic: the graph's writers pay nothing)."""
    if args.foxglove is None:
        return None
    host, port = parse_address(args.foxglove)
    check_positive("--foxglove-current-rate", args.foxglove_current_rate)
    bridge = start_live_view(host, port, namespaces(args), args.foxglove_current_rate,
                             processes=args.processes)
    print(f"{PROG}: Foxglove live view at {bridge.address}", flush=True)
    return bridge


def check_args(args: argparse.Namespace) -> None:
    """Refuse contradictory or out-of-range options before anything starts."""
    if args.rate is not None:
        if args.mode != "paced":
            raise ConfigError("--rate applies to --mode paced only (lockstep runs as fast as "
                              "the nodes go)")
        check_range("--rate", args.rate, RATE_MIN, RATE_MAX, "sim seconds per wall second")
    check_positive("--duration", args.duration)
    check_positive("--wall-limit", args.wall_limit)
    if args.vehicles is not None:
        if args.vehicles < 1:
            raise ConfigError(f"--vehicles must be >= 1, got {args.vehicles}")
        if args.namespace:
            raise ConfigError("--vehicles N names the namespaces car1..carN itself: give "
                              "either --vehicles or --namespace")
    check_positive("--external-timeout", args.external_timeout)
    roles = external_roles(args)
    if args.check and len(roles) != 1:
        raise ConfigError("--check tries one node of yours: give --external ROLE with one role")
    if args.one_process and args.processes:
        raise ConfigError("--one-process and --processes contradict each other: give one")
    if args.check and (args.record or args.processes):
        raise ConfigError("--check runs your node alone (no plant, no bag): leave out "
                          "--record and --processes")
    if roles and args.inputs_from and "driver" in roles:
        raise ConfigError("--inputs-from replays the recorded reference through our driver: "
                          "it does not combine with --external driver")
    if args.inputs_from and args.vehicle:
        raise ConfigError("--inputs-from re-runs the recorded vehicle: --vehicle does not apply "
                          "(use --set or --params to change its parameters)")
    namespaces(args)


def namespaces(args: argparse.Namespace) -> list[str]:
    """The vehicles' namespaces ("/" for one vehicle without one); refuses names ROS does not
    take and a namespace given twice."""
    if args.vehicles:
        return [f"/car{i + 1}" for i in range(args.vehicles)]
    out: list[str] = []
    for name in args.namespace or [""]:
        ns = "/" + name.strip("/")
        if len(ns) > MAX_NAMESPACE_CHARS:
            raise ConfigError(f"--namespace {name[:20]!r}... ({len(name)} characters): at most "
                              f"{MAX_NAMESPACE_CHARS} characters")
        if ns != "/" and not _NAMESPACE.match(ns):
            raise ConfigError(f"--namespace {name!r}: not a ROS namespace (names of letters, "
                              "digits and _, not starting with a digit, separated by /)")
        if ns in out:
            raise ConfigError(f"--namespace {name!r} is given twice: each vehicle needs its own")
        out.append(ns)
    return out


def load_inputs(args: argparse.Namespace
                ) -> tuple[dict[str, "Config"], "Scenario", float | None]:
    """({namespace: config}, scenario, duration [s] or None) of the run: from a recorded bag
    or from the named files."""
    if args.inputs_from:
        configs, scenario, recorded = inputs_from_bag(args.inputs_from, parse_set(args.set),
                                                      args.params or (), namespaces(args))
        if args.scenario and args.scenario not in (scenario.name, scenario.source):
            raise ConfigError(f"--scenario {args.scenario!r}: the bag of --inputs-from holds "
                              f"scenario {scenario.name!r}, which a re-run keeps (leave out "
                              "--scenario)")
        if args.duration is not None and args.duration > recorded + RECORDED_SLACK:
            raise ConfigError(f"--duration {args.duration:g} s: the bag of --inputs-from "
                              f"holds {recorded:.3f} s of references")
        return configs, scenario, args.duration or recorded
    configs, scenario = load_run_inputs(args.scenario or DEFAULT_SCENARIO, args.vehicle,
                                        args.set, args.params, namespaces(args))
    for config in configs.values():
        check_duration(args.duration, scenario, config)
    return configs, scenario, args.duration


def build_vehicles(args: argparse.Namespace, configs: dict[str, "Config"], scenario: "Scenario",
                   duration: float | None, managed: bool = True) -> Vehicles:
    """[(namespace, node parameters)] of every vehicle (``configs``: {namespace: config});
    the first one publishes /clock. ``managed`` False: for nodes started by hand
    (``--write-params``)."""
    ref_bag = os.path.abspath(args.inputs_from) if args.inputs_from else ""
    roles = external_roles(args)
    if "traction" in roles and not all(c["traction"]["enabled"] for c in configs.values()):
        raise ConfigError("--external traction: the run has no traction role (traction.enabled "
                          "is false; --set traction.enabled=true turns it on)")
    # another process's writers may match a moment after this one's: the plant settles
    delay = PROCESS_START_DELAY if (args.processes or roles or not managed) else 0.0
    vehicles: Vehicles = []
    for i, ns in enumerate(namespaces(args)):
        vehicles.append((ns, node_parameters(
            configs[ns], scenario, args.mode, duration or 0.0, rate=args.rate,
            record=bool(args.record), publish_clock=(i == 0), start_delay=delay,
            reference_bag=ref_bag, managed=managed, external=roles,
            # a user's node that stalls is named by its consumer's watchdog (input_timeout,
            # 10 s), before the plant's own wait for gates gives up
            command_timeout=EXTERNAL_COMMAND_TIMEOUT if roles else 10.0)))
        if roles:
            stagger_timeouts(vehicles[-1][1], configs[ns], roles)
    return vehicles


# Our lockstep controllers with an input timeout (the plant's is its command_timeout).
TIMED_INPUTS = ("speed_pi", "traction", "current_pi", "commutation")
DEFAULT_INPUT_TIMEOUT = 10.0   # s, the nodes' input_timeout default (nodes/parameters.py)


def stagger_timeouts(params: dict[str, dict[str, Any]], config: "Config",
                     roles: Sequence[str]) -> None:
    """A user's node that stops answering is named by the node that reads its output: the
    nodes further down wait twice as long for their inputs, so they do not fail first."""
    settings = contract.role_settings(config)
    first = {reader for role in roles for topic in contract.ROLES[role].outputs
             for reader in contract.readers(topic, settings, tuple(roles))}
    for name, values in params.items():
        if name in TIMED_INPUTS and name not in first:
            values["input_timeout"] = 2.0 * float(values.get("input_timeout",
                                                             DEFAULT_INPUT_TIMEOUT))


def write_params(args: argparse.Namespace, vehicles: Vehicles, recs: Recorders) -> int:
    """``--write-params FILE``: every vehicle's node sections (the recorders' too with
    --record), keyed by the nodes' full names; an existing file is not overwritten."""
    path = args.write_params
    if os.path.exists(path):
        raise ConfigError(f"--write-params {path!r}: exists; choose a new file name")
    sections: dict[str, dict[str, Any]] = {}
    for ns, params in vehicles:
        for node, values in params.items():
            sections[node_fqn(ns, node)] = {"ros__parameters": values}
    for ns, rp in recs:
        sections[node_fqn(ns, "recorder")] = {"ros__parameters": rp}
    tmp = f"{path}.tmp{os.getpid()}"
    with open(tmp, "w", encoding="utf-8") as fh:
        yaml.safe_dump(sections, fh, sort_keys=False)
    os.replace(tmp, path)
    roles = external_roles(args)
    print(f"{PROG}: wrote {path}: the sections of "
          + ", ".join(sorted(sections)) + "; start each node with --ros-args --params-file "
          f"{path} (they bring themselves up: autostart)"
          + (f"; the plant expects your node(s) for {', '.join(roles)}" if roles else ""))
    return 0


def record_plan(args: argparse.Namespace, configs: dict[str, "Config"], scenario: "Scenario",
                vehicles: Vehicles) -> Recorders:
    """[(namespace, recorder parameters)]: one bag per vehicle, in a subdirectory when several."""
    if not args.record:
        return []
    plans: Recorders = []
    for ns, _ in vehicles:
        sub = ns.strip("/")
        out = args.record if len(vehicles) == 1 else os.path.join(args.record, sub)
        if len(vehicles) > 1:
            os.makedirs(args.record, exist_ok=True)
        if os.path.exists(out) and (not os.path.isdir(out) or os.listdir(out)):
            raise ConfigError(f"--record {out!r}: exists and is not empty; choose a new directory")
        plans.append((ns, recorder_parameters(configs[ns], scenario, out, args.compression,
                                              mode=args.mode, rate=args.rate)))
    return plans


def launch_processes(vehicles: Vehicles, recs: Recorders, tty: bool, wall_limit: float | None,
                     external: ExternalNodes | None = None,
                     lines: ProgressLines | None = None) -> int:
    """Run the graph with one process per node; returns the exit status."""
    # each plant's sim time and the RTF, and every node's last status, from /diagnostics:
    # started before the nodes, so it hears the final status of a node that fails (its reason,
    # e.g. a user's node breaking its role's contract, is the launcher's line then)
    monitor = PlantProgress([ns for ns, _ in vehicles])
    monitor.start()
    warnings = []
    try:
        code, message = run_processes(vehicles, recs, tty, wall_limit,
                                      monitor.text if tty or lines else None,
                                      external=external, lines=lines,
                                      # statuses taken as they come, named by live nodes
                                      poll=monitor.text)
    finally:
        monitor.drain()                 # the statuses the nodes sent as they stopped
        warnings = monitor.warnings()   # the nodes' last statuses on /diagnostics
        monitor.close()
    if tty:
        sys.stderr.write("\n")
    for node, level, text in warnings:
        if level == "ERROR" and code not in (0, EXIT_INTERRUPTED):
            # the node failed: its reason, as the in-process graph reports it
            print(f"{PROG}: node {node} failed: {text}", file=sys.stderr)
        elif tty or lines:
            print(f"{PROG}: warning: {node} reported {level} on /diagnostics: {text}",
                  file=sys.stderr)
    print(f"{PROG}: {message}", file=sys.stderr if code else sys.stdout)
    refused = refusal.refused_start(warnings)   # its recorder, stopped with it, holds no run
    if refused and code == 1:
        for line in refusal.discard_refused_bags(recs, refused):
            print(f"{PROG}: {line}", file=sys.stderr)
    return code


def load_changes(args: argparse.Namespace) -> Sequence[Change]:
    """The parameter changes a re-run applies: those recorded in the --inputs-from bag."""
    if not args.inputs_from:
        return []
    changes = recorded_changes(bag.custom_data(args.inputs_from))
    if changes and args.processes:
        print(f"{PROG}: the recording changed parameters at run time ({describe(changes)}); "
              "a run with --processes does not re-apply them: leave out --processes",
              file=sys.stderr)
        return []
    if changes:
        print(f"{PROG}: re-applying the parameter changes made during the recording: "
              f"{describe(changes)}")
    return changes


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``halfev-launch``; returns the exit status (see the module docstring)."""
    collect_once_at_exit()
    args = parse_args(argv)
    apply_safe_defaults()
    try:
        check_args(args)
        args.rate = DEFAULT_RATE if args.rate is None else args.rate
        configs, scenario, duration = load_inputs(args)
        if args.write_params:
            vehicles = build_vehicles(args, configs, scenario, duration, managed=False)
            return write_params(args, vehicles, record_plan(args, configs, scenario, vehicles))
        vehicles = build_vehicles(args, configs, scenario, duration)
        if args.check:
            from halfev_ros.graph.conformance import run_check
            return run_check(PROG, vehicles[0], external_roles(args)[0], args.external_timeout)
        foxglove_settle(args, vehicles)
        recs = record_plan(args, configs, scenario, vehicles)
        changes = load_changes(args)
        # another graph in a namespace of this one: refused before anything starts (held
        # until this process ends)
        lock = NamespaceLock(ns for ns, _ in vehicles)
        refusal.refuse_a_taken_namespace([node_fqn(ns, n) for ns, params in vehicles
                                  for n in graph_nodes(params)]
                                 + [node_fqn(ns, "recorder") for ns, _ in recs])
        bridge = start_foxglove(args)
    except (UserError, OSError) as exc:
        return fail(PROG, exc)
    except KeyboardInterrupt:
        print(f"\n{PROG}: interrupted before the start", file=sys.stderr)
        return EXIT_INTERRUPTED
    tty = sys.stderr.isatty() and not args.quiet
    # not on a terminal: a progress line every 10 s of wall time
    lines = ProgressLines(PROG) if not (tty or args.quiet) else None
    t0 = time.monotonic()
    external = ExternalNodes(vehicles, args.external_timeout) if args.external else None
    try:
        reason = one_process_reason(args, vehicles, changes)
        if args.processes:
            code = launch_processes(vehicles, recs, tty, args.wall_limit, external, lines)
        elif reason is None:
            code = launch_vehicle_processes(vehicles, recs, tty, args.wall_limit, lines)
        else:
            if len(vehicles) > 1 and not args.one_process:
                print(f"{PROG}: the {len(vehicles)} vehicles run in this process: {reason}",
                      flush=True)
            code = launch_in_process(vehicles, recs, tty, args.wall_limit, changes, external,
                                     lines, view=bridge if isinstance(bridge, InProcessView)
                                     else None)
    finally:
        if bridge is not None:
            for line in bridge.stop():
                if line.startswith(("served:", "halfev-foxglove-bridge:")):
                    print(f"{PROG}: Foxglove {line}", file=sys.stderr)
    if code == 0:
        print_summaries(recs, configs, scenario, time.monotonic() - t0)
    lock.release()
    return code


def print_summaries(recs: Recorders, configs: dict[str, "Config"], scenario: "Scenario",
                    wall: float) -> None:
    """halfev-sim's summary table of every recorded vehicle (``wall`` [s]: the launch's wall
    time, start-up included); without a recording, where to get one."""
    if not recs:
        print(f"{PROG}: (--record DIR gives the run's summary table, as halfev-sim prints it)")
        return
    for ns, params in recs:
        try:
            text = format_bag_summary(params["output"], ns, configs[ns], scenario, wall)
        except UserError as exc:
            print(f"{PROG}: no summary of {params['output']}: {exc}", file=sys.stderr)
            continue
        print(f"{PROG}: {ns} summary (bag {params['output']}; real-time factor over the "
              f"launch's wall time)\n{text}")

