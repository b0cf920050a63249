# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Sections 1, 2 and 6 of ``halfev-bench`` in one process: the cases and their child process.

In-process cases run in a fresh child (``--role inproc``), all cases of a section
interleaved over the rounds; the child prints one result line per case. A case of several
vehicles in processes of their own starts one ``--role vehicle`` child per vehicle
(:mod:`.vehicleprocs`).
"""

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

from halfev_ros.tools.bench.bare import recorded_count, run_bare_in_process
from halfev_ros.tools.bench.common import (
    BARE_RATIO,
    GRAPH_RATE,
    PROG,
    RESULT_TAG,
    SPEED_RATE,
    BenchError,
    bench_command,
    bench_ns,
    expected_messages,
    foreign_nodes,
    load_inputs,
    spin_until_done,
    tail,
    vm_hwm_mb,
)
from halfev_ros.tools.bench.vehicleprocs import GO, READY, run_vehicle_processes

if TYPE_CHECKING:
    from halfev_ros.graph.inprocess import InProcessGraph
    from halfev_ros.tools.bench.common import Case, Result

# Warm-up runs (untimed) load compiled code and DDS once per kind of case.
WARM_BARE_SPEED_TICKS = 10           # speed-loop ticks of the bare warm-up
WARM_GRAPH_DURATION = 0.02           # sim seconds of the graph warm-up
WARM_BARE_LIMIT, WARM_GRAPH_LIMIT = 60.0, 120.0   # their wall limits [s]
# The child may take this many wall limits beyond one per timed run, plus a margin [s].
CHILD_SPARE_LIMITS = 2
CHILD_MARGIN = 60.0


def graph_case(label: str, scen: str, veh: str | None, current_rate: float, record: bool,
               duration: float, limit: float, vehicles: int = 1,
               foxglove: bool = False, vehicle_processes: bool = False) -> "Case":
    """An in-process case of the full graph: ``current_rate`` [Hz] with a 1 kHz speed loop,
    ``duration`` [s] of sim time, ``limit`` [s] of wall time; ``foxglove``: the Foxglove
    bridge of ``halfev-launch --foxglove`` runs with a client reading every channel;
    ``vehicle_processes``: each vehicle in a process of its own, as ``halfev-launch`` runs
    several (:mod:`.vehicleprocs`)."""
    return dict(label=label, kind="graph", scenario=scen, vehicle=veh,
                current_rate=float(current_rate), speed_rate=SPEED_RATE, vehicles=vehicles,
                duration=duration, record=record, wall_limit=limit, foxglove=foxglove,
                vehicle_processes=vehicle_processes)


class _Foxglove:
    """The live view ``halfev-launch --foxglove`` serves in one process (fed by the nodes'
    publish calls) and a reading client process, for a bench case."""

    def __init__(self, names: Sequence[str]) -> None:
        import subprocess
        import sys

        from halfev_ros.graph.inprocess_view import InProcessView
        from halfev_ros.nodes.foxglove_bridge import DEFAULT_CURRENT_RATE
        self.bridge = InProcessView("127.0.0.1", 0, names, DEFAULT_CURRENT_RATE).start()
        self.client = subprocess.Popen([sys.executable, "-m", "halfev_ros.tools.bench.foxclient",
                                        self.bridge.address], stdout=subprocess.DEVNULL)

    def stop(self) -> None:
        """Stop the bridge, then its client (killed when it does not end)."""
        self.bridge.stop()
        try:
            self.client.wait(10.0)
        except Exception:  # noqa: BLE001 - a client that does not go is ended
            self.client.kill()
            self.client.wait()


def bare_case(label: str, ticks: int, warmup: int, record: bool, limit: float) -> "Case":
    """An in-process case of the bare stand-ins."""
    return dict(label=label, kind="bare", ticks=ticks, warmup=warmup, ratio=BARE_RATIO,
                record=record, wall_limit=limit)


def _graph_failures(graph: "InProcessGraph") -> str | None:
    """The failed nodes of ``graph`` as one line, or None."""
    bad = graph.failed()
    if not bad:
        return None
    return "; ".join(f"{n.get_fully_qualified_name()}: {n.failure}" for n in bad)


def run_graph_in_process(scenario_name: str, vehicle: str | None, current_rate: float,
                         speed_rate: float, vehicles: int, duration: float, record: bool,
                         wall_limit: float, foxglove: bool = False, *,
                         first: int = 0) -> "Result":
    """One lockstep run of the real graph (``graph.inprocess.InProcessGraph``), the vehicles
    ``car<first + 1>`` on (the one of index 0 publishes ``/clock``).

    Returns a dict: ticks/s per vehicle, real-time factor, published and recorded message
    counts, the first vehicle's ``ticks`` and the window ``start``, ``end`` (steady clock
    [s]). Wall time runs from the earliest plant start (graph connected) to the first
    vehicle's finish.
    """
    from halfev_ros.graph.inprocess import InProcessGraph
    from halfev_ros.graph.params import node_parameters, recorder_parameters
    config, scenario = load_inputs(scenario_name, vehicle, current_rate, speed_rate)
    tmp = tempfile.mkdtemp(prefix="halfev_bench_graph_")
    names = [bench_ns(f"car{first + i + 1}") for i in range(vehicles)]
    # with the bridge: the launcher's settle time for its discovery (wall time before the
    # timed run; the ticks/s count from the plant's start)
    settle = 3.0 if foxglove else 0.0
    plan = [(ns, node_parameters(config, scenario, "lockstep", duration, record=record,
                                 publish_clock=(first + i == 0), start_delay=settle))
            for i, ns in enumerate(names)]
    recs = [(ns, recorder_parameters(config, scenario, os.path.join(tmp, ns.strip("/"))))
            for ns in names] if record else []
    fox = _Foxglove(names) if foxglove else None
    try:
        graph = InProcessGraph(plan, recs)
        if fox:
            fox.bridge.attach(graph)
    except BaseException:
        if fox:
            fox.stop()
        raise
    recorders = list(graph.recorders)
    try:
        spin_until_done(graph.executor, [p.done for p in graph.plants], wall_limit,
                        lambda: _graph_failures(graph))
        problem = _graph_failures(graph)
        if problem:
            raise BenchError(problem)
        t_end = graph.plants[0].now_steady()
        t_start = min(p.wall_start for p in graph.plants)
        graph.drain()
        wall = t_end - t_start
        plant = graph.plants[0]
        out = {"ticks_per_s": plant.tick / wall, "rtf": plant.tick * plant.plant.dt / wall,
               "ticks": plant.tick, "start": t_start, "end": t_end}
    finally:
        if fox:
            fox.bridge.detach()
        graph.shutdown()   # closes the recorders: their counts are final afterwards
        shutil.rmtree(tmp, ignore_errors=True)
        if fox:
            fox.stop()
    if record:
        first = graph.plants[0]   # the first vehicle's recorder, the first vehicle's messages
        out["published"] = expected_messages(first.tick, first.ratio, publish_clock=True,
                                             final_row=True)
        out["recorded"] = recorded_count(recorders[0].stats())
    return out


def run_case_once(case: "Case") -> "Result":
    """One run of an in-process case: {"ticks_per_s", "rtf", "published", "recorded"}."""
    if case["kind"] == "bare":
        tps, pub, rec = run_bare_in_process(bench_ns("bare"), case["ticks"], case["warmup"],
                                            case["ratio"], case["record"], case["wall_limit"])
        return {"ticks_per_s": tps, "rtf": None, "published": pub, "recorded": rec}
    if case.get("vehicle_processes") and case["vehicles"] > 1:
        return run_vehicle_processes(case)
    return run_graph_in_process(case["scenario"], case["vehicle"], case["current_rate"],
                                case["speed_rate"], case["vehicles"], case["duration"],
                                case["record"], case["wall_limit"],
                                case.get("foxglove", False))


def _report_foreign_nodes() -> None:
    """Print the nodes of other programs in this domain as a result line labelled ``_domain``."""
    import rclpy
    from rclpy.context import Context
    context = Context()
    rclpy.init(args=[], context=context)
    try:
        print(RESULT_TAG + json.dumps({"label": "_domain", "foreign": foreign_nodes(context)}),
              flush=True)
    finally:
        rclpy.try_shutdown(context=context)


def _warm_up(cases: Sequence["Case"]) -> None:
    """Load compiled code and warm DDS once per kind of case, untimed."""
    warm: dict[str, Callable[[Case], object]] = {
        "bare": lambda c: run_bare_in_process(bench_ns("bare"), WARM_BARE_SPEED_TICKS * c["ratio"],
                                              0, c["ratio"], False, WARM_BARE_LIMIT),
        "graph": lambda c: run_graph_in_process(c["scenario"], c["vehicle"], GRAPH_RATE,
                                                SPEED_RATE, 1, WARM_GRAPH_DURATION, False,
                                                WARM_GRAPH_LIMIT),
    }
    for kind in sorted({c["kind"] for c in cases}):
        first = next(c for c in cases if c["kind"] == kind)
        try:
            warm[kind](first)
        except Exception as exc:  # noqa: BLE001 - the timed runs report it per case
            print(f"{PROG}: warm-up of the {kind} runs failed: {exc}", file=sys.stderr)


def _run_rounds(cases: Sequence["Case"], rounds: int) -> dict[str, "Result"]:
    """{label: result} of ``rounds`` rounds over ``cases``; a failed case stops with its error."""
    results = {c["label"]: {"label": c["label"], "ticks_per_s": [], "rtf": [], "published": 0,
                            "recorded": 0} for c in cases}
    for _ in range(rounds):
        for case in cases:
            res = results[case["label"]]
            if "error" in res:
                continue
            try:
                r = run_case_once(case)
            except Exception as exc:  # noqa: BLE001 - reported to the parent, which prints it
                res["error"] = (str(exc) if isinstance(exc, BenchError)
                                else f"{type(exc).__name__}: {exc}")
                continue
            res["ticks_per_s"].append(r["ticks_per_s"])
            res["rtf"].append(r["rtf"])
            if case["record"]:
                res["published"] += r["published"]
                res["recorded"] += r["recorded"]
    return results


def role_inproc(args: argparse.Namespace) -> int:
    """Run the in-process cases of ``--spec`` (JSON ``{"rounds", "cases", "check_domain"}``).

    One run of every case per round, so that slow drifts of the machine's load hit all
    cases alike; prints one result line per case.
    """
    spec = json.loads(args.spec)
    cases = spec["cases"]
    if spec.get("check_domain"):
        _report_foreign_nodes()
    _warm_up(cases)
    results = _run_rounds(cases, spec["rounds"])
    hwm = vm_hwm_mb()
    for case in cases:
        results[case["label"]]["vmhwm_mb"] = hwm
        print(RESULT_TAG + json.dumps(results[case["label"]]), flush=True)
    return 0


def run_inproc_child(cases: Sequence["Case"], rounds: int, wall_limit: float,
                     check_domain: bool = False) -> dict[str, "Result"]:
    """Run in-process cases in a fresh child process, ``rounds`` interleaved rounds.

    A child of its own keeps the measured process free of earlier runs: its peak RSS is that of
    the graph (and the stand-ins) alone, and every child starts DDS afresh.
    """
    with tempfile.NamedTemporaryFile("w+", prefix="halfev_bench_child_", suffix=".log",
                                     delete=False) as err:
        path = err.name
    try:
        with open(path, "w", encoding="utf-8") as err:
            try:
                spec = json.dumps({"rounds": rounds, "cases": cases,
                                   "check_domain": check_domain})
                child_limit = (wall_limit * (CHILD_SPARE_LIMITS + rounds * len(cases))
                               + CHILD_MARGIN)
                proc = subprocess.run(bench_command("--role", "inproc", "--spec", spec),
                                      stdout=subprocess.PIPE, stderr=err, text=True,
                                      timeout=child_limit)
            except subprocess.TimeoutExpired:
                raise BenchError(f"in-process benchmark child did not finish: "
                                 f"{tail(path)}") from None
        results: dict[str, Result] = {}
        for line in proc.stdout.splitlines():
            if line.startswith(RESULT_TAG):
                r = json.loads(line[len(RESULT_TAG):])
                results[r["label"]] = r
        missing = [c["label"] for c in cases if c["label"] not in results]
        if missing:
            raise BenchError(f"in-process benchmark child (status {proc.returncode}) gave no "
                             f"result for "
                             f"{', '.join(missing)}: {tail(path)}")
        return results
    finally:
        os.unlink(path)


def role_vehicle(args: argparse.Namespace) -> int:
    """``--role vehicle``: the vehicle ``index`` of a several-vehicle case (``--spec``)."""
    case = json.loads(args.spec)
    index = case["index"]

    def run(duration: float, limit: float) -> "Result":
        return run_graph_in_process(case["scenario"], case["vehicle"], case["current_rate"],
                                    case["speed_rate"], 1, duration, False, limit,
                                    first=index)
    try:
        run(WARM_GRAPH_DURATION, WARM_GRAPH_LIMIT)   # compiled code and DDS, untimed
        print(READY, flush=True)
        if sys.stdin.readline() != GO:
            return 1
        result: dict[str, Any] = dict(run(case["duration"], case["wall_limit"]))
    except Exception as exc:  # noqa: BLE001 - reported to the benchmark, which names it
        result = {"error": f"{type(exc).__name__}: {exc}"}
    print(RESULT_TAG + json.dumps(result), flush=True)
    return 0

