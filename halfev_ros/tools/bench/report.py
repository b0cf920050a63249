# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The report of ``halfev-bench``: sections of figures, targets, and ``name: value`` lines.

``docs/performance.md`` explains every figure.
"""

import math
import os
import statistics
import sys
import time
from collections.abc import Iterable, Sequence
from typing import TYPE_CHECKING, TypeVar

from halfev_ros.tools.bench.common import GRAPH_RATE, PROG, Settings, progress

if TYPE_CHECKING:
    from halfev_ros.tools.bench.measure import Measurements

Figure = float | None              # a figure of the report (None: not measured)
F = TypeVar("F", bound=Figure)

# Targets: (figure, comparison, threshold, text).
TARGETS = (
    ("graph_lockstep_recorder_on_ratio_to_bare", ">=", 0.70,
     "lockstep, one process, recorder on, 10k/1k: >= 70 % of the bare-with-recorder limit"),
    ("graph_lockstep_5k_recorder_on_rtf", ">=", 1.0,
     "lockstep, one process, recorder on, 5k/1k: >= 1.0x real time"),
    ("graph_lockstep_recorder_off_ratio_to_bare", ">=", 0.75,
     "lockstep, one process, recorder off, 10k/1k: >= 75 % of the bare one-process limit"),
    ("recording_cost_ratio", ">=", 0.85,
     "lockstep, one process, 10k/1k: RTF with the recorder >= 85 % of the RTF without"),
    ("graph_processes_recorder_off_ratio_to_bare", ">=", 0.70,
     "lockstep, one process per node, recorder off: >= 70 % of the bare per-process limit"),
    ("graph_lockstep_foxglove_ratio_to_recorder_off", ">=", 0.90,
     "lockstep, one process, with the Foxglove bridge and a client reading every channel: "
     ">= 90 % of the ticks/s without it"),
    ("offline_rtf", ">=", 50.0, "offline runner (no current-loop signals): >= 50x real time"),
    ("offline_rtf_record_current", ">=", 20.0,
     "offline runner (with current-loop signals): >= 20x real time"),
    ("vehicles_2_speedup", ">=", 1.7,
     "two vehicles: >= 1.7x the ticks/s in all of one vehicle (on 2 cores)"),
    ("sim_command_overhead", "<=", 1.5,
     "halfev-sim: wall time <= 1.5x the runner's own time"),
    ("sim_output_mb", "<=", 25.0, "halfev-sim: default output <= 25 MB"),
    ("report_vs_sim", "<=", 1.5,
     "halfev-report on the halfev-sim bag: wall time <= 1.5x halfev-sim's"),
    ("peak_rss_mb", "<", 400.0, "peak RSS of the in-process graph < 400 MB"),
    ("recorder_dropped", "==", 0, "the recorder drops nothing"),
    ("sweep_speedup_2_vs_1", ">=", 1.8,
     "sweep, 2 Dask workers vs 1: >= 1.8x the points per second"),
    ("sweep_overhead_pct", "<", 5.0,
     "sweep, per-point overhead of 1 worker against the bare offline run: < 5 %"),
    ("testing_overhead_s", "<", 3.0,
     "run_graph, a short run (warm cache): < 3 s of wall time beyond its ticking"),
)
# Targets of sections that a run may leave out (--quick without --sweep).
OPTIONAL_TARGETS = {"sweep_speedup_2_vs_1", "sweep_overhead_pct", "sim_command_overhead",
                    "sim_output_mb", "report_vs_sim", "vehicles_2_speedup"}
COMPARE = {">=": lambda v, t: v >= t, "<": lambda v, t: v < t, "<=": lambda v, t: v <= t,
           "==": lambda v, t: v == t}
# The in-process graph cases measured against a bare case of the same round.
BARE_OF = {"graph_lockstep_recorder_on": "bare_with_recorder",
           "graph_lockstep_recorder_off": "bare_one_process"}
RATIO_ROUNDS = "median over rounds of the ratio measured in the same round"
# fmt: values from this size on get no decimals, from TENS on one, below three.
THOUSANDS, TENS = 1000, 10
US_PER_S = 1e6


def median(values: Iterable[float | None]) -> float:
    """Median of the finite ``values``, NaN without any."""
    values = [v for v in values if v is not None and math.isfinite(v)]
    return statistics.median(values) if values else float("nan")


def paired_ratio(numerators: Iterable[float | None],
                 denominators: Iterable[float | None]) -> float:
    """Median over rounds of numerator/denominator measured in the same round."""
    return median([ratio(a, b) for a, b in zip(numerators, denominators, strict=False)])


def ratio(a: float | None, b: float | None) -> float:
    """``a / b``, NaN when either is missing or not finite or ``b <= 0``."""
    if a is None or b is None or not (math.isfinite(a) and math.isfinite(b) and b > 0):
        return float("nan")
    return a / b


def fmt(value: Figure) -> str:
    """A figure as text: integers as they are, floats to a sensible precision, missing as nan."""
    if isinstance(value, bool) or value is None:
        return "nan"
    if isinstance(value, int):
        return str(value)
    if not math.isfinite(value):
        return "nan"
    if abs(value) >= THOUSANDS:
        return f"{value:.0f}"
    if abs(value) >= TENS:
        return f"{value:.1f}"
    return f"{value:.3f}"


def runs_text(values: Sequence[Figure]) -> str:
    """``runs: 1.0, 2.0`` of the per-round values."""
    return "runs: " + ", ".join(fmt(v) for v in values) if values else "no runs"


class Report:
    """Figures (printed as ``name: value`` at the end), report lines and failures."""

    def __init__(self) -> None:
        self.figures: dict[str, Figure] = {}
        self.errors: list[str] = []
        self.published = 0
        self.recorded = 0

    @staticmethod
    def section(title: str) -> None:
        """Print the heading of a section."""
        print(f"\n== {title} ==", flush=True)

    @staticmethod
    def line(text: str) -> None:
        """Print one line of a section."""
        print("  " + text, flush=True)

    def set(self, name: str, value: F) -> F:
        """Keep figure ``name`` for the end of the report; returns ``value``."""
        self.figures[name] = value
        return value

    def error(self, what: str, exc: object) -> None:
        """Note a failed measurement (listed at the end of the report; progress on stderr now)."""
        text = str(exc) or repr(exc)
        self.errors.append(f"{what}: {text}")
        progress(f"FAILED {what}: {text.splitlines()[0]}")

    def count(self, label: str, published: int, recorded: int) -> None:
        """Recorder check of one kind of run: messages published by the graph vs written to
        the bag."""
        self.set(f"{label}_published", published)
        self.set(f"{label}_recorded", recorded)
        self.published += published
        self.recorded += recorded
        self.line(f"  messages published {published}, recorded {recorded}"
                  + ("" if published == recorded else f"  ({published - recorded} missing)"))



def print_header(s: Settings, m: "Measurements") -> None:
    """The first lines: the run sizes, the domain and what else uses it."""
    print(f"{PROG}: {s['repeats']} round(s), ROS_DOMAIN_ID {os.environ['ROS_DOMAIN_ID']}, "
          f"discovery range "
          f"{os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE') or '(ROS_LOCALHOST_ONLY)'}, "
          f"{os.cpu_count()} CPUs, scenario {m.scenario.name}; figures are medians over the "
          f"rounds, ratios the {RATIO_ROUNDS}")
    if m.foreign:
        print(f"WARNING: ROS_DOMAIN_ID {os.environ['ROS_DOMAIN_ID']} is also used by "
              f"{len(m.foreign)} other node(s) (e.g. {', '.join(m.foreign[:3])}); their traffic "
              "(/clock at least) and CPU load can disturb the figures: set ROS_DOMAIN_ID to a "
              "free domain")


def section_bare(rep: Report, s: Settings, m: "Measurements") -> None:
    """Section 1: the bare stand-ins' ticks/s."""
    rep.section("1. bare middleware limit (stand-ins with empty callbacks; "
                "10 current ticks per speed tick)")
    for label, text in (("bare_one_process", "one process"),
                        ("bare_with_recorder",
                         "one process + recorder (real Recorder, MCAP zstd)")):
        r = m.main[label]
        tps = rep.set(f"{label}_ticks_per_s", median(r["ticks_per_s"]))
        rep.line(f"{text}: {fmt(tps)} ticks/s  ({runs_text(r['ticks_per_s'])}; "
                 f"{s['bare_ticks']} ticks each)")
        if label == "bare_with_recorder" and r["ticks_per_s"]:
            rep.count(label, r["published"], r["recorded"])
    bare = m.proc.bare
    tps = rep.set("bare_processes_ticks_per_s", median(bare))
    rep.line(f"every stand-in its own process: {fmt(tps)} ticks/s  ({runs_text(bare)})")


def section_graph_in_process(rep: Report, m: "Measurements") -> None:
    """Section 2: the in-process graph against its bare case."""
    rep.section("2. full graph, lockstep, one process "
                "(graph.inprocess.InProcessGraph, reference fidelity)")
    for case in m.main_cases:
        if case["kind"] != "graph":
            continue
        label = case["label"]
        r = m.main[label]
        tps = rep.set(f"{label}_ticks_per_s", median(r["ticks_per_s"]))
        rtf = rep.set(f"{label}_rtf", median(r["rtf"]))
        text = (f"{case['current_rate'] / 1000:g} kHz / 1 kHz, recorder "
                f"{'on' if case['record'] else 'off'}"
                f"{', Foxglove bridge + client' if case.get('foxglove') else ''}: "
                f"{fmt(tps)} ticks/s, RTF {fmt(rtf)}")
        if label in BARE_OF:
            bare = m.main[BARE_OF[label]]["ticks_per_s"]
            q = rep.set(f"{label}_ratio_to_bare", paired_ratio(r["ticks_per_s"], bare))
            text += f", {fmt(q)} of {BARE_OF[label]}"
        if case.get("foxglove"):
            off = m.main["graph_lockstep_recorder_off"]["ticks_per_s"]
            q = rep.set(f"{label}_ratio_to_recorder_off", paired_ratio(r["ticks_per_s"], off))
            text += f", {fmt(q)} of recorder off without them"
        rep.line(text + f"  ({runs_text(r['ticks_per_s'])}; {case['duration']:g} s sim each)")
        if case["record"] and r["ticks_per_s"]:
            rep.count(label, r["published"], r["recorded"])
    on, off = (m.main.get(f"graph_lockstep_recorder_{k}", {}).get("rtf") for k in ("on", "off"))
    if on and off:
        q = rep.set("recording_cost_ratio", paired_ratio(on, off))
        rep.line(f"recording cost: RTF with the recorder {fmt(q)} of the RTF without "
                 f"({RATIO_ROUNDS})")


def section_processes(rep: Report, s: Settings, m: "Measurements") -> None:
    """Section 3: one process per node."""
    rep.section("3. full graph, lockstep, one process per node (graph.processes.run_processes)")
    proc = m.proc
    timing = ("timing: the plant's 'run complete' wall time (from its start, once the graph is "
              "connected) of ")
    if s["process_method"] == "diff":
        rep.line(timing + f"a {s['process_time']:g} s run minus that of a {s['short_time']:g} s "
                 "run: process start-up, loading of compiled code and first deliveries cancel out")
    else:
        rep.line(timing + f"one {s['process_time']:g} s run; start-up is excluded, first-tick "
                 "costs are not")
    for key in ("off", "on"):
        label = f"graph_processes_recorder_{key}"
        rtf = rep.set(f"{label}_rtf", median(proc.rtf[key]))
        tps = rep.set(f"{label}_ticks_per_s", rtf * GRAPH_RATE)
        q = rep.set(f"{label}_ratio_to_bare",
                    paired_ratio([x * GRAPH_RATE for x in proc.rtf[key]], proc.bare))
        rep.line(f"10 kHz / 1 kHz, recorder {key}: {fmt(tps)} ticks/s, RTF {fmt(rtf)}, "
                 f"{fmt(q)} of bare_processes  (RTF {runs_text(proc.rtf[key])})")
    if proc.rtf["on"]:
        rep.count("graph_processes_recorder_on", proc.published, proc.recorded)
        for note in proc.notes:
            rep.line(f"    {note}")


def section_split(rep: Report, m: "Measurements") -> None:
    """The two-process split: the plant in one process, the controllers in another."""
    rep.section("two-process split (plant in one process, driver + speed_pi + current_pi + "
                "commutation in another)")
    split = m.proc.rtf["split"]
    rtf = rep.set("two_process_split_rtf", median(split))
    tps = rep.set("two_process_split_ticks_per_s", rtf * GRAPH_RATE)
    q = rep.set("two_process_split_ratio_to_bare",
                paired_ratio([x * GRAPH_RATE for x in split], m.proc.bare))
    rep.line(f"10 kHz / 1 kHz: {fmt(tps)} ticks/s, RTF {fmt(rtf)}, {fmt(q)} of bare_processes "
             f"(five stand-in processes)  (RTF {runs_text(split)}; timing as in section 3)")


def section_offline(rep: Report, s: Settings, m: "Measurements") -> None:
    """Section 4: the offline runner."""
    rep.section("4. offline runner (sim.run, no middleware)")
    duration = s["offline_time"] if s["offline_time"] is not None else m.scenario.duration
    for record, label in ((False, "offline_rtf"), (True, "offline_rtf_record_current")):
        vals = m.offline.get(record, [])
        v = rep.set(label, median(vals))
        rep.line(f"record_current={record}: RTF {fmt(v)}  ({runs_text(vals)}; {duration:g} s "
                 f"of {m.scenario.name})")


def section_memory(rep: Report, m: "Measurements") -> None:
    """Section 5: peak resident memory."""
    rep.section("5. peak memory and recorder counts")
    rss = rep.set("peak_rss_mb",
                  m.main["graph_lockstep_recorder_on"].get("vmhwm_mb") or float("nan"))
    rep.line(f"in-process graph (VmHWM of the process running sections 1-2): {fmt(rss)} MB")
    v = rep.set("peak_rss_processes_mb", m.proc.rss_processes or float("nan"))
    rep.line(f"one process per node (sum of the children's VmHWM, recorder on): {fmt(v)} MB")
    v = rep.set("peak_rss_two_process_split_mb", m.proc.rss_split or float("nan"))
    rep.line(f"two-process split (sum of both): {fmt(v)} MB")
    dropped = rep.published - rep.recorded
    rep.set("recorder_published", rep.published)
    rep.set("recorder_recorded", rep.recorded)
    rep.set("recorder_dropped", dropped)
    rep.line(f"all recorded runs (published = ticks x topics per tick of the contract; recorded "
             f"= written to the bag): published {rep.published}, recorded {rep.recorded}, "
             f"dropped {dropped}")


def section_scaling(rep: Report, s: Settings, m: "Measurements") -> None:
    """Section 6: rates and vehicle counts."""
    rep.section(f"6. scaling (lockstep, one process, recorder off, {s['scale_ticks']} ticks "
                "per run)")
    for case in m.scale_cases:
        label = case["label"]
        r = m.scale[label]
        tps = rep.set(f"{label}_ticks_per_s", median(r["ticks_per_s"]))
        rtf = rep.set(f"{label}_rtf", median(r["rtf"]))
        if case["vehicles"] == 1 and label.startswith("scale_rate"):
            us = US_PER_S / tps if tps > 0 else float("nan")
            rep.line(f"current loop {case['current_rate'] / 1000:g} kHz / speed loop 1 kHz: "
                     f"{fmt(tps)} ticks/s, {fmt(us)} us per tick, RTF {fmt(rtf)}")
        else:
            n = case["vehicles"]
            total = rep.set(f"{label}_total_ticks_per_s", tps * n)
            rep.line(f"{n} vehicle(s), 10 kHz / 1 kHz: {fmt(tps)} ticks/s per vehicle "
                     f"({fmt(total)} in all), RTF {fmt(rtf)}")
    one, two = (rep.figures.get(f"scale_vehicles_{n}_total_ticks_per_s") for n in (1, 2))
    if one and two:
        q = rep.set("vehicles_2_speedup", two / one)
        rep.line(f"two vehicles: {fmt(q)}x the ticks/s in all of one")
    hwm = next((m.scale[c["label"]].get("vmhwm_mb") for c in m.scale_cases
                if m.scale[c["label"]].get("vmhwm_mb")), None)
    if hwm:
        rep.line(f"peak RSS of the scaling process (one vehicle; several run in processes "
                 f"of their own, as halfev-launch runs them): {fmt(hwm)} MB")


def section_sweep(rep: Report, m: "Measurements") -> None:
    """Section 7: sweep throughput."""
    if m.sweep is None:
        return
    from halfev_ros.sim.sweep.bench import format_throughput
    rep.section("7. parameter sweep (halfev-sweep on a local Dask cluster; short_test points)")
    for text in format_throughput(m.sweep).splitlines():
        rep.line(text.strip())
    for n, w in m.sweep["workers"].items():
        rep.set(f"sweep_points_per_s_{n}_workers", w["points_per_s"])
    rep.set("sweep_bare_point_s", m.sweep["bare_point_s"])
    for key in ("speedup_2_vs_1", "overhead_pct", "dispatch_overhead_pct"):
        if key in m.sweep:
            rep.set(f"sweep_{key}", m.sweep[key])


def section_targets(rep: Report) -> None:
    """The targets, each met or not."""
    rep.section("targets (ratios measured in this run)")
    missed = 0
    for name, op, threshold, text in TARGETS:
        if name in OPTIONAL_TARGETS and name not in rep.figures:
            continue
        value = rep.figures.get(name, float("nan"))
        ok = (isinstance(value, (int, float)) and math.isfinite(value)
              and COMPARE[op](value, threshold))
        missed += not ok
        rep.line(f"{'PASS' if ok else 'MISS'}  {text}: {fmt(value)}")
    rep.set("targets_missed", missed)


def section_figures(rep: Report, t_begin: float) -> None:
    """Every figure as ``name: value``, then the failures."""
    rep.set("bench_wall_s", time.monotonic() - t_begin)
    if rep.errors:
        rep.section("failed measurements")
        for e in rep.errors:
            rep.line(e.replace("\n", "\n    "))
    rep.section("figures")
    for name, value in rep.figures.items():
        print(f"{name}: {fmt(value)}")
    sys.stdout.flush()


def print_report(rep: Report, s: Settings, m: "Measurements", t_begin: float) -> None:
    """Every section, in order; the figures they set are printed last."""
    print_header(s, m)
    section_bare(rep, s, m)
    section_graph_in_process(rep, m)
    section_processes(rep, s, m)
    section_split(rep, m)
    section_offline(rep, s, m)
    section_memory(rep, m)
    section_scaling(rep, s, m)
    section_sweep(rep, m)
    from halfev_ros.tools.bench.startup import section_startup
    section_startup(rep, m.startup)
    from halfev_ros.tools.bench.commands import section_commands
    section_commands(rep, m.commands)
    section_targets(rep)
    section_figures(rep, t_begin)
