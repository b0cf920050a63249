# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""What ``halfev-bench`` measures, in the order it runs: the figures for the report."""

import argparse
from typing import TYPE_CHECKING, Any

from halfev_ros.tools.bench.common import (
    GRAPH_RATE,
    BenchError,
    Case,
    Result,
    Settings,
    load_inputs,
    progress,
)
from halfev_ros.tools.bench.graphcases import bare_case, graph_case, run_inproc_child
from halfev_ros.tools.bench.multiprocess import ProcessFigures, measure_processes

if TYPE_CHECKING:
    from halfev_ros.config.scenario import Scenario
    from halfev_ros.tools.bench.report import Report

# Sim seconds of the untimed offline run that loads the compiled code.
OFFLINE_WARM_UP = 0.01
# Points of the sweep-throughput grid of section 7 (short_test, 1.5 s of sim time each).
SWEEP_POINTS = 32
# The lower current-loop rate of section 2 [Hz].
REDUCED_RATE = 5000


class Measurements:
    """The results of every section, as the report reads them."""

    def __init__(self, scenario: "Scenario") -> None:
        self.scenario = scenario
        self.main_cases: list[Case] = []
        self.main: dict[str, Result] = {}
        self.foreign: list[str] = []
        self.proc = ProcessFigures()       # measure() sets the measured ones
        self.offline: dict[bool, list[float]] = {}     # {record_current: [RTF per round]}
        self.scale_cases: list[Case] = []
        self.scale: dict[str, Result] = {}
        self.sweep: dict[str, Any] | None = None   # sim.sweep.bench.throughput figures
        self.startup: dict[str, Any] | None = None   # bench.startup figures of run_graph
        self.commands: dict[str, Any] | None = None  # bench.commands figures


def settings(args: argparse.Namespace) -> Settings:
    """Run sizes of ``--quick`` and of the full benchmark; explicit options win."""
    quick = args.quick

    def pick(value: Any, quick_value: Any, full_value: Any) -> Any:
        return value if value is not None else (quick_value if quick else full_value)

    s = {
        "repeats": pick(args.repeats, 1, 3),
        "sim_time": pick(args.sim_time, 0.2, 2.0),
        "process_time": pick(args.process_time, 0.4, 1.5),
        "process_method": args.process_method or ("single" if quick else "diff"),
        "bare_ticks": pick(args.bare_ticks, 3000, 30000),
        "offline_time": pick(args.offline_time, 5.0, None),
        "rates": args.rates or ([5000.0, 10000.0] if quick
                                else [2000.0, 5000.0, 10000.0, 20000.0]),
        "vehicles": args.vehicles or ([1, 2] if quick else [1, 2, 4]),
        "scale_ticks": pick(args.scale_ticks, 2000, 10000),
        "sweep": args.sweep or not quick,
        "commands": args.commands or not quick,
    }
    # the short run of the diff method, and the bare warm-up: a tenth, whole speed ticks
    s["short_time"] = min(0.05, s["process_time"] / 4)
    s["bare_warmup"] = max(10, s["bare_ticks"] // 10) // 10 * 10
    return s


def child_results(rep: "Report", what: str, cases: list[Case], rounds: int, limit: float,
                  check_domain: bool = False) -> dict[str, Result]:
    """{label: result} of ``cases`` run in a child; a failure is noted in ``rep`` and the
    cases get empty results."""
    try:
        res = run_inproc_child(cases, rounds, limit, check_domain)
    except BenchError as exc:
        rep.error(what, exc)
        res = {}
    for case in cases:
        r = res.setdefault(case["label"], {"ticks_per_s": [], "rtf": [], "published": 0,
                                           "recorded": 0, "vmhwm_mb": None,
                                           "error": "no result" if not res else None})
        if r.get("error"):
            rep.error(case["label"], r["error"])
    return res


def main_cases(s: Settings, scen: str, veh: str, limit: float) -> list[Case]:
    """Sections 1 and 2 in one process, bare and graph cases alternating."""
    bare_ticks, warmup, sim = s["bare_ticks"], s["bare_warmup"], s["sim_time"]
    return [
        bare_case("bare_one_process", bare_ticks, warmup, False, limit),
        graph_case("graph_lockstep_recorder_off", scen, veh, GRAPH_RATE, False, sim, limit),
        graph_case("graph_lockstep_foxglove", scen, veh, GRAPH_RATE, False, sim, limit,
                   foxglove=True),
        bare_case("bare_with_recorder", bare_ticks, warmup, True, limit),
        graph_case("graph_lockstep_recorder_on", scen, veh, GRAPH_RATE, True, sim, limit),
        graph_case("graph_lockstep_5k_recorder_on", scen, veh, REDUCED_RATE, True, sim, limit),
    ]


def scale_cases(s: Settings, scen: str, veh: str, limit: float) -> list[Case]:
    """Section 6: ``scale_ticks`` ticks per run, over the rates and the vehicle counts."""
    ticks = s["scale_ticks"]
    cases = [graph_case(f"scale_rate_{fc / 1000:g}k", scen, veh, fc, False, ticks / fc, limit)
             for fc in s["rates"]]
    # several vehicles as halfev-launch runs them: one process each
    cases += [graph_case(f"scale_vehicles_{n}", scen, veh, GRAPH_RATE, False, ticks / GRAPH_RATE,
                         limit, vehicles=n, vehicle_processes=True) for n in s["vehicles"]]
    return cases


def measure_offline(rep: "Report", s: Settings, scen: str, veh: str,
                    scenario: "Scenario") -> dict[bool, list[float]]:
    """{record_current: [RTF per round]} of the offline runner."""
    progress("offline runner")
    offline: dict[bool, list[float]] = {}
    try:
        from halfev_ros.sim import runner as sim
        config, _ = load_inputs(scen, veh)
        sim.run(config, scenario, OFFLINE_WARM_UP, record_current=True)  # not timed
        for _ in range(s["repeats"]):
            for record in (False, True):
                res = sim.run(config, scenario, s["offline_time"], record_current=record)
                offline.setdefault(record, []).append(res.duration / res.wall_time)
    except Exception as exc:  # noqa: BLE001 - a failing runner is reported; the rest goes on
        rep.error("offline runner", exc)
    return offline


def measure(rep: "Report", s: Settings, args: argparse.Namespace,
            scenario: "Scenario") -> Measurements:
    """Every measurement (progress on stderr); failures are noted in ``rep``."""
    limit, scen, veh, rounds = args.wall_limit, args.scenario, args.vehicle, s["repeats"]
    m = Measurements(scenario)
    m.main_cases = main_cases(s, scen, veh, limit)
    progress(f"in-process runs: {len(m.main_cases)} cases x {rounds} round(s)")
    m.main = child_results(rep, "in-process runs", m.main_cases, rounds, limit,
                           check_domain=True)
    m.foreign = m.main.get("_domain", {}).get("foreign", [])
    m.proc = measure_processes(rep, s, scen, veh, limit)
    m.offline = measure_offline(rep, s, scen, veh, scenario)
    m.scale_cases = scale_cases(s, scen, veh, limit)
    progress(f"scaling runs: {len(m.scale_cases)} cases x {rounds} round(s)")
    m.scale = child_results(rep, "scaling runs", m.scale_cases, rounds, limit)
    from halfev_ros.tools.bench.startup import RUN_DURATION, measure_startup
    m.startup = measure_startup(rep, rounds, limit, min(RUN_DURATION, s["sim_time"]))
    if s["sweep"]:
        m.sweep = measure_sweep(rep)
    if s["commands"]:
        from halfev_ros.tools.bench.commands import measure_commands
        m.commands = measure_commands(rep, scen, veh, limit)
    return m


def measure_sweep(rep: "Report") -> dict[str, Any] | None:
    """Sweep throughput with 1 and 2 Dask workers (section 7), or None when it failed."""
    from halfev_ros.sim.sweep.bench import throughput
    progress(f"sweep runs: {SWEEP_POINTS} short_test points on 1 and 2 workers")
    try:
        return throughput("short_test", points=SWEEP_POINTS, workers=(1, 2), repeat=3)
    except Exception as exc:  # noqa: BLE001 - a failing sweep is reported; the rest stands
        rep.error("sweep runs", exc)
        return None
