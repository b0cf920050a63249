# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""``halfev-soak``: a long paced run, one process per node, with the recorder; a benchmark.

    halfev-soak [--duration 600] [--rate 0.1] [--scenario paper_2022] [--vehicle NAME]
                [--out DIR] [--sample 30] [--keep]

It runs the graph as ``halfev-launch --processes --mode paced --record`` for
``--duration`` s of wall time and reports every node's resident memory (start, end,
growth), the plant's round-trip latency over time (from its ``/diagnostics``) and
whether the bag reads back complete (one message per tick on every tick topic).
Exit status: 0 the run completed and the bag is complete, 1 otherwise, 2 bad input.
DDS stays on loopback unless the user chose a discovery range. Details:
docs/tools.md ("halfev-soak"); measured runs: docs/robustness.md ("Soak").
"""

import argparse
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

from halfev_ros import contract
from halfev_ros.config.params import ConfigError, load_config, loop_ratio
from halfev_ros.config.scenario import Scenario
from halfev_ros.graph.params import node_parameters, recorder_parameters
from halfev_ros.graph.processes import (
    EXIT_INTERRUPTED,
    PROCESS_START_DELAY,
    StopOnSignal,
    raise_interrupt,
    start_graph,
    stop_graph,
)
from halfev_ros.io import diagnostics
from halfev_ros.procexit import collect_once_at_exit
from halfev_ros.rosenv import apply_safe_defaults
from halfev_ros.tools.runargs import RATE_MAX, RATE_MIN, ToolParser

if TYPE_CHECKING:
    from halfev_ros.config.params import Config

PROG = "halfev-soak"
NAMESPACE = "/"
PLANT_FQN = "/plant"
# The plant may wait this long for the graph to connect [s]: the processes start and
# compile concurrently on a possibly loaded machine.
PLANT_START_TIMEOUT = 60.0
# Longest wait for the plant's first ticking diagnostics (the start figures) [s].
START_WAIT = 120.0
START_POLL = 0.5
# Wall time the run may take beyond --duration before the soak gives up on it [s].
FINISH_MARGIN = 120.0
# The recorder's graph scan period [s] (for a topic whose type it does not know yet).
RECORDER_RESCAN = 0.2
# Time a node process gets to shut down cleanly at the end [s].
STOP_GRACE = 30.0
KIB_PER_MIB = 1024
# A private DDS domain id is picked from this many, from the process id.
DOMAIN_IDS = 100


def rss_kib(pid: int) -> int | None:
    """Resident set size of process ``pid`` [KiB], or None when it has exited."""
    try:
        with open(f"/proc/{pid}/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1])
    except OSError:
        return None
    return None


class _DiagnosticsMonitor:
    """A small rclpy node that keeps the latest status of every node of the soak's graph
    (its key-values as a nested dict, :func:`halfev_ros.io.diagnostics.unflatten`)."""

    def __init__(self, namespace: str) -> None:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.context import Context
        from rclpy.experimental import EventsExecutor

        from halfev_ros.nodes.guard import DIAGNOSTICS_QOS
        self.rclpy = rclpy
        self.context = Context()
        rclpy.init(args=[], context=self.context)
        self.node = rclpy.create_node("soak_monitor", namespace=namespace, context=self.context)
        self.latest: dict[str, dict[str, Any]] = {}
        self.hardware_id = diagnostics.hardware_id(namespace)
        self.node.create_subscription(DiagnosticArray, diagnostics.TOPIC, self._on_diag,
                                      DIAGNOSTICS_QOS)
        self.executor = EventsExecutor(context=self.context)
        self.executor.add_node(self.node)

    def _on_diag(self, msg: Any) -> None:
        for status in msg.status:
            name = diagnostics.node_of(status.name)
            if name is not None and status.hardware_id == self.hardware_id:
                self.latest[name] = diagnostics.unflatten((kv.key, kv.value)
                                                          for kv in status.values)

    def spin(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=min(0.1, max(end - time.monotonic(), 0.001)))

    def close(self) -> None:
        self.executor.remove_node(self.node)
        self.node.destroy_node()
        self.rclpy.try_shutdown(context=self.context)


def bag_completeness(path: str, namespace: str, n_ticks: int, ratio: int
                     ) -> tuple[dict[str, tuple[int, int, int]], bool]:
    """Read every message of the bag back.

    Returns ({tick topic: (messages in the bag, published, ticks)}, whether the bag holds
    every message published). Published is the producer's count the recorder wrote into
    the bag as it closed it (by the producer's sequence numbers): in paced mode a
    controller that drops a stale input answers no command that tick (the plant's
    fail-safe covers it), which is no loss of the recording. Without that record (the
    recorder was killed) one message per tick is expected.
    """
    from halfev_ros.io import bag
    ns = namespace.rstrip("/")
    names: dict[str, int] = {}
    for t in contract.TOPICS:
        name = t.name if t.name.startswith("/") else f"{ns}/{t.name}"
        names[name] = n_ticks if contract.TICK_LOOP[t.name] == "current" else n_ticks // ratio
        if t.name == "plant_state":   # the plant's last row: the end of the run
            names[name] += 1
    recorded = bag.recording_counts(path) or {}
    got = dict.fromkeys(names, 0)
    for topic, _, _, _ in bag.read_raw(path, topics=list(names)):
        got[topic] += 1
    counts = {name: (got[name], recorded.get(name, {}).get("published", ticks), ticks)
              for name, ticks in names.items()}
    return counts, all(g == p for g, p, _ in counts.values())


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    """The options of ``halfev-soak`` (see ``--help``)."""
    ap = ToolParser(prog=PROG, description=(__doc__ or "").split("\n\n")[0])
    ap.add_argument("--duration", type=float, default=600.0, help="wall time of the run [s]")
    ap.add_argument("--rate", type=float, default=0.1,
                    help="sim seconds per wall second (paced)")
    ap.add_argument("--scenario", default="paper_2022")
    ap.add_argument("--vehicle", default=None)
    ap.add_argument("--out", default=None,
                    help="bag directory (default: a temporary one, removed)")
    ap.add_argument("--sample", type=float, default=30.0, help="report period [s]")
    ap.add_argument("--keep", action="store_true", help="keep the temporary bag")
    return ap.parse_args(argv)


def load_inputs(args: argparse.Namespace) -> tuple["Config", Scenario]:
    """(config, scenario) of the soak; ConfigError for bad options."""
    for key in ("duration", "rate", "sample"):
        v = getattr(args, key)
        if not (v > 0 and math.isfinite(v)):
            raise ConfigError(f"--{key} must be a positive number, got {v}")
    if not RATE_MIN <= args.rate <= RATE_MAX:
        raise ConfigError(f"--rate must be within {RATE_MIN:g} and {RATE_MAX:g} sim seconds per "
                          f"wall second, got {args.rate:g}")
    scenario = Scenario.load(args.scenario)
    config = load_config(args.vehicle or scenario.vehicle)
    if args.out and os.path.exists(args.out) and os.listdir(args.out):
        raise ConfigError(f"--out {args.out!r}: exists and is not empty; choose a new directory")
    return config, scenario


class Plan:
    """The run's length: whole speed-loop ticks that fit ``rate * duration`` of sim time."""

    def __init__(self, plant: Mapping[str, Any], rate: float, duration: float) -> None:
        self.ratio = loop_ratio(plant)
        self.current_rate = plant["current_loop_rate"]             # [Hz]
        speed_dt = self.ratio / self.current_rate                  # [s]
        n_speed = int(round(rate * duration / speed_dt))
        self.sim_s = n_speed * speed_dt
        self.n_ticks = n_speed * self.ratio                        # current-loop ticks


def graph_parameters(config: "Config", scenario: Scenario, plan: Plan, rate: float,
                     out: str) -> tuple[dict[str, dict[str, Any]], dict[str, Any]]:
    """(node parameters, recorder parameters) of the paced, recorded run."""
    params = node_parameters(config, scenario, mode="paced", duration=plan.sim_s, rate=rate,
                             record=True, start_delay=PROCESS_START_DELAY)
    params["plant"]["start_timeout"] = PLANT_START_TIMEOUT
    rec = recorder_parameters(config, scenario, out)
    # with traction control on, recorder_parameters adds traction_ref: its node waits for
    # the recorder as a reader
    optional = [t.name for t in contract.OPTIONAL_TOPICS if t.name in rec.get("topics", ())]
    rec["topics"] = [t.name for t in contract.TOPICS + contract.EVENT_TOPICS] + optional
    rec["rescan_period"] = RECORDER_RESCAN
    return params, rec


def wait_for_start(monitor: _DiagnosticsMonitor, plant: "subprocess.Popen[Any]") -> None:
    """Spin until the plant ticks (connected, compiled, first diagnostics out)."""
    wait_end = time.monotonic() + START_WAIT
    while plant.poll() is None and time.monotonic() < wait_end and \
            monitor.latest.get(PLANT_FQN, {}).get("tick", 0) == 0:
        monitor.spin(START_POLL)


def _mib(kib: int | None) -> float:
    """KiB in MiB; NaN for a process whose RSS was never read (it had exited)."""
    return math.nan if kib is None else kib / KIB_PER_MIB


def _row(wall: float, d: Mapping[str, Any], current_rate: float,
         rss: Mapping[str, int | None], names: Sequence[str]) -> str:
    lat = d.get("latency_ms", {})
    nan = float("nan")
    sim_t = d.get("tick", 0) / current_rate
    return (f"{wall:7.0f} {sim_t:8.2f} {lat.get('mean', nan):9.3f} {lat.get('p99', nan):7.2f} "
            f"{lat.get('max', nan):7.2f} {d.get('overrun_ticks', 0):8d} "
            f"{d.get('failsafe_ticks', 0):8d}  "
            + " ".join(f"{_mib(rss[n]):.1f}" for n in names))


def sample(monitor: _DiagnosticsMonitor, procs: Sequence[tuple[str, "subprocess.Popen[Any]"]],
           plan: Plan, args: argparse.Namespace, rss: dict[str, int | None]) -> bool:
    """Print one row per ``--sample`` period until the plant exits; ``rss`` is updated."""
    names = [n for n, _ in procs]
    plant = dict(procs)["plant"]
    print(f"{'wall s':>7} {'sim s':>8} {'lat mean':>9} {'p99':>7} {'max':>7} {'overrun':>8} "
          f"{'failsafe':>8}  RSS MiB " + " ".join(names), flush=True)
    t0 = time.monotonic()
    deadline = t0 + args.duration + FINISH_MARGIN
    while plant.poll() is None and time.monotonic() < deadline:
        monitor.spin(args.sample)
        dead = [(n, p.returncode) for n, p in procs if n != "plant" and p.poll() is not None]
        if dead:
            print(f"{PROG}: node(s) died: {dead}", file=sys.stderr)
            break
        for n, p in procs:
            r = rss_kib(p.pid)
            if r is not None:
                rss[n] = r
        d = monitor.latest.get(PLANT_FQN, {})
        print(_row(time.monotonic() - t0, d, plan.current_rate, rss, names), flush=True)
    return plant.poll() == 0


def run_graph(tmp: str, params: dict[str, dict[str, Any]], rec: dict[str, Any], plan: Plan,
              args: argparse.Namespace) -> tuple[bool, dict[str, Any], dict[str, int | None],
                                                 dict[str, int | None]]:
    """Run and watch the graph. Returns (plant completed, last plant diagnostics,
    {node: RSS at the start [KiB]}, {node: RSS at the end [KiB]})."""
    procs: list[tuple[str, subprocess.Popen[Any]]] = []
    monitor: _DiagnosticsMonitor | None = None
    start_rss: dict[str, int | None] = {}
    last_rss: dict[str, int | None] = {}
    try:
        procs = [(label.rsplit("/", 1)[-1], p)
                 for label, p in start_graph(tmp, [(NAMESPACE, params)], [(NAMESPACE, rec)])]
        monitor = _DiagnosticsMonitor(NAMESPACE)
        print(f"{PROG}: {args.duration:g} s wall at rate {args.rate:g} = {plan.sim_s:g} s sim "
              f"({plan.n_ticks} current-loop ticks), scenario {rec['scenario_name']}, "
              f"ROS_DOMAIN_ID {os.environ['ROS_DOMAIN_ID']}, bag {rec['output']}", flush=True)
        wait_for_start(monitor, dict(procs)["plant"])
        start_rss = {name: rss_kib(p.pid) for name, p in procs}
        last_rss = dict(start_rss)
        plant_ok = sample(monitor, procs, plan, args, last_rss)
        final = monitor.latest.get(PLANT_FQN, {})
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        plant_ok, final = False, {}
    finally:
        if monitor is not None:
            monitor.close()
        stop_graph(procs, grace=STOP_GRACE)
    return plant_ok, final, start_rss, last_rss


def report(out: str, plan: Plan, plant_ok: bool, final: Mapping[str, Any],
           start_rss: Mapping[str, int | None], last_rss: Mapping[str, int | None]) -> int:
    """Print the RSS growth, the latency and the bag's completeness; returns the exit status."""
    print("RSS (KiB) start -> end:")
    for n, s in start_rss.items():
        e = last_rss.get(n)
        if s is not None and e is not None:
            print(f"  {n:<12} {s:8d} -> {e:8d}  ({e - s:+d} KiB)")
    lat = final.get("latency_ms", {})
    print(f"plant: run max latency {lat.get('run_max', float('nan')):.2f} ms over "
          f"{lat.get('run_n', 0)} samples, {final.get('overrun_ticks', '?')} overrun ticks, "
          f"{final.get('failsafe_ticks', '?')} fail-safe ticks")
    counts, complete = bag_completeness(out, NAMESPACE, plan.n_ticks, plan.ratio)
    print(f"  {'topic':<16} {'in bag':>9} / {'published':>9}")
    for name, (got, published, ticks) in counts.items():
        unanswered = f"  ({ticks - published} ticks without one)" if published < ticks else ""
        print(f"  {name:<16} {got:9d} / {published:9d}"
              f"{'' if got == published else '  INCOMPLETE'}{unanswered}")
    print(f"bag {'complete' if complete else 'INCOMPLETE'}; "
          f"plant {'completed' if plant_ok else 'did not complete'}")
    return 0 if complete and plant_ok else 1


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``halfev-soak``; returns the exit status (0 complete, 1 incomplete or failed,
    2 bad input, 130 interrupted)."""
    collect_once_at_exit()
    args = parse_args(argv)
    apply_safe_defaults()
    # a private DDS domain unless the user chose one: another graph on this host in the same
    # domain would mix its messages into this run's topics
    os.environ.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % DOMAIN_IDS))
    try:
        config, scenario = load_inputs(args)
    except ConfigError as exc:
        print(f"{PROG}: {exc}", file=sys.stderr)
        return ConfigError.exit_code
    plan = Plan(config["plant"], args.rate, args.duration)
    tmp = tempfile.mkdtemp(prefix="halfev_soak_")
    out = args.out or os.path.join(tmp, "bag")
    params, rec = graph_parameters(config, scenario, plan, args.rate, out)
    try:
        # SIGTERM, and SIGINT where the shell ignores it, stop the run as Ctrl-C does
        with StopOnSignal(raise_interrupt) as stop:
            outcome = run_graph(tmp, params, rec, plan, args)
        try:
            code = report(out, plan, *outcome)
        except Exception as exc:  # noqa: BLE001 - an unreadable bag is a soak failure
            print(f"{PROG}: cannot read the bag back: {exc}", file=sys.stderr)
            code = 1
        return EXIT_INTERRUPTED if stop.requested is not None else code
    finally:
        if not args.out and not args.keep:
            shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
