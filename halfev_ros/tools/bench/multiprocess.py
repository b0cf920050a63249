# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Section 3 of ``halfev-bench``: the graph with one process per node, and a two-process split.

The plant's own "run complete" log line gives the wall time of a run (from its start,
once the graph is connected); ``--process-method diff`` takes the difference of a long
and a short run (:func:`slope`) so that start-up and first-tick costs cancel out.
"""

import argparse
import functools
import os
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING, NamedTuple, TypeVar

from halfev_ros.config.params import ConfigError
from halfev_ros.graph.params import node_parameters, recorder_parameters, write_params_file
from halfev_ros.graph.processes import (
    EXIT_INTERRUPTED,
    PROCESS_START_DELAY,
    executable,
    run_processes,
    stop_processes,
)
from halfev_ros.tools.bench.bare import run_bare_processes
from halfev_ros.tools.bench.common import (
    BARE_RATIO,
    CURRENT_TOPICS,
    LOG_TAIL,
    PROG,
    SPEED_TOPICS,
    BenchError,
    RssSampler,
    bench_command,
    bench_ns,
    captured_output,
    expected_messages,
    load_inputs,
    parse_run_complete,
    progress,
    tail,
)

if TYPE_CHECKING:
    from halfev_ros.config.params import Config
    from halfev_ros.tools.bench.common import Settings
    from halfev_ros.tools.bench.report import Report

# The controllers process idles in slices of this length between failure checks [s].
IDLE_SLICE = 0.5
# The split's plant may take this long beyond the wall limit [s] (start-up of two processes).
SPLIT_MARGIN = 60.0
# Fewest ticks of a bare per-process run (half the in-process ticks otherwise).
MIN_BARE_PROCESS_TICKS = 100


class ProcessRun(NamedTuple):
    """One recorded or unrecorded ``run_processes`` run."""
    sim: float              # sim seconds, from the plant's log
    wall: float             # wall seconds, from the plant's log
    published: int | None   # messages the graph published (recorded runs)
    recorded: int | None    # messages in the bag (recorded runs)
    rss_mb: float           # summed peak RSS of the children [MB]
    note: str               # which topics came short, when recorded != published


class SplitRun(NamedTuple):
    """One two-process split run."""
    sim: float
    wall: float
    rss_mb: float


def _bag_counts(out_dir: str, config: "Config", sim: float, ns: str, log_text: str,
                duration: float) -> tuple[int, int, str]:
    """(published, recorded, note) of a recorded multi-process run of ``sim`` seconds."""
    from halfev_ros.io.bag import read_metadata
    meta = read_metadata(out_dir)
    if not meta:
        raise BenchError(f"recorder of the --processes run left no metadata.yaml in {out_dir}")
    plant = config["plant"]
    ratio = int(round(plant["current_loop_rate"] / plant["speed_loop_rate"]))
    n_ticks = int(round(sim * plant["current_loop_rate"]))
    published = expected_messages(n_ticks, ratio, final_row=True)
    counts = {t["topic_metadata"]["name"]: int(t["message_count"])
              for t in meta.get("topics_with_message_count", ())}
    # the tick topics only: the event topics (diagnostics, faults) come on change
    ticks = {name if name.startswith("/") else f"{ns.rstrip('/')}/{name}"
             for name in CURRENT_TOPICS + SPEED_TOPICS}
    recorded = sum(n for name, n in counts.items() if name in ticks)
    note = ""
    if recorded != published:
        note = records_note(counts, ns, n_ticks, ratio, log_text, duration)
    return published, recorded, note


def run_graph_processes(scenario_name: str, vehicle: str | None, duration: float, record: bool,
                        wall_limit: float) -> ProcessRun:
    """One ``graph.processes.run_processes`` run of ``duration`` [s] sim: a :class:`ProcessRun`."""
    config, scenario = load_inputs(scenario_name, vehicle)
    tmp = tempfile.mkdtemp(prefix="halfev_bench_proc_")
    ns = bench_ns("car1")
    out_dir = os.path.join(tmp, "bag")
    try:
        plan = [(ns, node_parameters(config, scenario, "lockstep", duration, record=record,
                                     start_delay=PROCESS_START_DELAY))]
        recs = [(ns, recorder_parameters(config, scenario, out_dir))] if record else []
        log = os.path.join(tmp, "run.log")
        with RssSampler() as rss, captured_output(log):
            code, message = run_processes(plan, recs, False, wall_limit)
        with open(log, encoding="utf-8", errors="replace") as fh:
            text = fh.read()
        if code == EXIT_INTERRUPTED:
            raise KeyboardInterrupt  # run_processes stopped the graph: the bench stops too
        if code != 0:
            raise BenchError(f"halfev-launch --processes (recorder {'on' if record else 'off'}, "
                             f"{duration:g} s): {message}; last output:\n{tail(log)}")
        sim, wall = parse_run_complete(text, "halfev-launch --processes")
        published: int | None = None
        recorded: int | None = None
        note = ""
        if record:
            published, recorded, note = _bag_counts(out_dir, config, sim, ns, text, duration)
        return ProcessRun(sim, wall, published, recorded, rss.total_mb, note)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def records_note(counts: Mapping[str, int], ns: str, n_ticks: int, ratio: int, log_text: str,
                 duration: float) -> str:
    """Which topics of a recorded multi-process run came short, with the recorder's own summary."""
    short = []
    for name in CURRENT_TOPICS + SPEED_TOPICS:
        full = name if name.startswith("/") else f"{ns}/{name}"
        want = n_ticks if name in CURRENT_TOPICS else n_ticks // ratio
        if counts.get(full, 0) != want:
            short.append(f"{full} {counts.get(full, 0)}/{want}")
    summary = [line.split("]: ", 1)[-1] for line in log_text.splitlines()
               if "recorder" in line and ("lost" in line or "closed:" in line or "behind" in line)]
    return (f"{duration:g} s run: recorded/published " + ", ".join(short)
            + ("; recorder: " + " | ".join(summary) if summary else ""))


def slope(short: tuple[float, float], long: tuple[float, float], what: str) -> float:
    """Real-time factor from a short and a long run: their difference removes the first-tick costs
    (lazy loading of compiled code, first deliveries) that both runs share."""
    (sim1, wall1), (sim2, wall2) = short, long
    if not (sim2 > sim1 and wall2 > wall1):
        raise BenchError(f"{what}: the long run ({sim2:g} s sim in {wall2:.3f} s) was not "
                         f"longer than the short one ({sim1:g} s sim in {wall1:.3f} s); use a "
                         "longer --process-time")
    return (sim2 - sim1) / (wall2 - wall1)


def role_controllers(args: argparse.Namespace, ros_args: Sequence[str]) -> int:
    """Driver, speed PI, current PI and commutation nodes in one process on one EventsExecutor.

    Node parameters and namespace come from ``--ros-args`` like any node's.
    """
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.experimental import EventsExecutor
    from rclpy.task import Future

    from halfev_ros.graph.lifecycle import BringUpError, bring_up_in_process
    from halfev_ros.nodes.commutation import CommutationNode
    from halfev_ros.nodes.current_pi import CurrentPINode
    from halfev_ros.nodes.driver import DriverNode
    from halfev_ros.nodes.speed_pi import SpeedPINode
    rclpy.init(args=[sys.argv[0], *ros_args])
    nodes = []
    try:
        for cls in (DriverNode, SpeedPINode, CurrentPINode, CommutationNode):
            nodes.append(cls())
        # all configured before any activation waits for its readers (the plant process's
        # own autostart brings it up; it waits until these report active)
        bring_up_in_process(nodes)
        executor = EventsExecutor()
        for node in nodes:
            executor.add_node(node)
        while rclpy.ok():
            failed = [n for n in nodes if n.exit_code]
            if failed:
                for n in failed:
                    print(f"{PROG}: node {n.get_fully_qualified_name()} failed: {n.failure}",
                          file=sys.stderr)
                return 1
            executor.spin_until_future_complete(Future(), timeout_sec=IDLE_SLICE)
        return 0
    except (KeyboardInterrupt, ExternalShutdownException):
        return 0
    except (ConfigError, BringUpError) as exc:
        print(f"{PROG}: {exc}", file=sys.stderr)
        return exc.exit_code
    finally:
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()


def _wait_split(procs: Sequence["subprocess.Popen[bytes]"], wall_limit: float, clog: str,
                plog: str) -> None:
    """Wait for the split's plant (``procs[1]``); BenchError when either process failed."""
    controllers, plant = procs
    try:
        code = plant.wait(timeout=wall_limit + SPLIT_MARGIN)
    except subprocess.TimeoutExpired:
        raise BenchError(f"two-process split: the plant did not finish within "
                         f"{wall_limit + SPLIT_MARGIN:g} s") from None
    if controllers.poll() is not None:
        raise BenchError(f"two-process split: the controllers process exited early "
                         f"(status {controllers.returncode}): {tail(clog, LOG_TAIL)}")
    if code != 0:
        raise BenchError(f"two-process split: the plant failed (status {code}): "
                         f"{tail(plog, LOG_TAIL)}")


def run_two_process_split(scenario_name: str, vehicle: str | None, duration: float,
                          wall_limit: float) -> SplitRun:
    """Plant alone in one process (its installed executable), all controllers in another:
    a :class:`SplitRun`."""
    config, scenario = load_inputs(scenario_name, vehicle)
    tmp = tempfile.mkdtemp(prefix="halfev_bench_split_")
    ns = bench_ns("car1")
    procs: list[subprocess.Popen[bytes]] = []
    try:
        params = os.path.join(tmp, "car1.yaml")
        write_params_file(params, ns, node_parameters(config, scenario, "lockstep", duration,
                                                      start_delay=PROCESS_START_DELAY,
                                                      managed=False))
        ros_args = ["--ros-args", "-r", f"__ns:={ns}", "--params-file", params]
        clog, plog = os.path.join(tmp, "controllers.log"), os.path.join(tmp, "plant.log")
        with RssSampler() as rss, open(clog, "w", encoding="utf-8") as cerr, \
                open(plog, "w", encoding="utf-8") as perr:
            procs.append(subprocess.Popen(bench_command("--role", "controllers", *ros_args),
                                          stdout=cerr, stderr=cerr))
            procs.append(subprocess.Popen(executable("plant") + ros_args, stdout=perr,
                                          stderr=perr))
            _wait_split(procs, wall_limit, clog, plog)
        with open(plog, encoding="utf-8", errors="replace") as fh:
            sim, wall = parse_run_complete(fh.read(), "two-process split")
        return SplitRun(sim, wall, rss.total_mb)
    finally:
        stop_processes(procs)
        shutil.rmtree(tmp, ignore_errors=True)


Run = TypeVar("Run", ProcessRun, SplitRun)


def _graph_run(scen: str, veh: str | None, record: bool, limit: float,
               duration: float) -> ProcessRun:
    return run_graph_processes(scen, veh, duration, record, limit)


def process_rtf(label: str, method: str, run: Callable[[float], Run],
                s: "Settings") -> tuple[float, list[Run]]:
    """RTF of one multi-process measurement by ``method``; returns (rtf, the runs)."""
    if method == "single":
        out = run(s["process_time"])
        if not out.wall > 0:
            raise BenchError(f"{label}: the plant reported {out.wall} s of wall time")
        return out.sim / out.wall, [out]
    short, long = run(s["short_time"]), run(s["process_time"])
    return slope((short.sim, short.wall), (long.sim, long.wall), label), [short, long]


class ProcessFigures:
    """What :func:`measure_processes` collects over the rounds."""

    def __init__(self) -> None:
        self.rtf: dict[str, list[float]] = {k: [] for k in ("off", "on", "split")}  # per round
        self.bare: list[float] = []     # ticks/s of the bare stand-ins per process, per round
        self.published = self.recorded = 0
        self.notes: list[str] = []
        self.rss_processes = self.rss_split = 0.0            # largest summed peak RSS [MB]
        self.failed: set[str] = set()


def _graph_rounds(rep: "Report", fig: ProcessFigures, s: "Settings", scen: str, veh: str | None,
                  limit: float) -> None:
    """One round of the graph per process, recorder off and on."""
    for key, record in (("off", False), ("on", True)):
        if key in fig.failed:
            continue
        label = f"graph_processes_recorder_{key}"
        try:
            rtf, runs = process_rtf(
                label, s["process_method"],
                functools.partial(_graph_run, scen, veh, record, limit), s)
        except BenchError as exc:
            rep.error(label, exc)
            fig.failed.add(key)
            continue
        fig.rtf[key].append(rtf)
        for r in runs:
            fig.rss_processes = max(fig.rss_processes, r.rss_mb)
            if record:
                fig.published += r.published or 0
                fig.recorded += r.recorded or 0
                if r.note:
                    fig.notes.append(r.note)


def measure_processes(rep: "Report", s: "Settings", scen: str, veh: str | None,
                      limit: float) -> ProcessFigures:
    """Rounds of: bare stand-ins per process, graph per process (recorder off, on),
    two-process split. Returns a :class:`ProcessFigures`."""
    fig = ProcessFigures()
    for i in range(s["repeats"]):
        progress(f"multi-process runs, round {i + 1} of {s['repeats']}")
        if "bare" not in fig.failed:
            try:
                ticks = max(s["bare_ticks"] // 2, MIN_BARE_PROCESS_TICKS)
                fig.bare.append(run_bare_processes(bench_ns("bare"), ticks, s["bare_warmup"],
                                                   BARE_RATIO, limit))
            except BenchError as exc:
                rep.error("bare_processes", exc)
                fig.failed.add("bare")
        _graph_rounds(rep, fig, s, scen, veh, limit)
        if "split" not in fig.failed:
            try:
                rtf, runs = process_rtf("two_process_split", s["process_method"],
                                        lambda d: run_two_process_split(scen, veh, d, limit), s)
                fig.rtf["split"].append(rtf)
                fig.rss_split = max([fig.rss_split] + [r.rss_mb for r in runs])
            except BenchError as exc:
                rep.error("two_process_split", exc)
                fig.failed.add("split")
    return fig
