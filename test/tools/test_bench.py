# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Smoke test of ``halfev-bench`` with tiny run sizes: output format and every figure present.

No speed thresholds: the machine is shared. The recorder counts are checked against
message counts worked out here from the run sizes and the topic contract.
"""

import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.graph  # every test here starts ROS nodes or processes

ROOT = Path(__file__).resolve().parents[2]

# Tiny sizes: one round, a few hundred ticks per run, two scale points.
ARGS = ["--quick", "--repeats", "1", "--sim-time", "0.02", "--bare-ticks", "300",
        "--process-time", "0.05", "--process-method", "single", "--offline-time", "0.1",
        "--rates", "10000", "--vehicles", "2", "--scale-ticks", "200",
        # section 9 times halfev-sim and halfev-report on the whole scenario: a short one
        "--commands", "--scenario", "short_test"]

FIGURES = [
    "bare_one_process_ticks_per_s", "bare_with_recorder_ticks_per_s", "bare_processes_ticks_per_s",
    "bare_with_recorder_published", "bare_with_recorder_recorded",
    "graph_lockstep_recorder_off_ticks_per_s", "graph_lockstep_recorder_off_rtf",
    "graph_lockstep_recorder_off_ratio_to_bare",
    "graph_lockstep_foxglove_ticks_per_s", "graph_lockstep_foxglove_rtf",
    "graph_lockstep_foxglove_ratio_to_recorder_off",
    "graph_lockstep_recorder_on_ticks_per_s", "graph_lockstep_recorder_on_rtf",
    "graph_lockstep_recorder_on_ratio_to_bare",
    "graph_lockstep_recorder_on_published", "graph_lockstep_recorder_on_recorded",
    "graph_lockstep_5k_recorder_on_ticks_per_s", "graph_lockstep_5k_recorder_on_rtf",
    "graph_lockstep_5k_recorder_on_published", "graph_lockstep_5k_recorder_on_recorded",
    "graph_processes_recorder_off_ticks_per_s", "graph_processes_recorder_off_rtf",
    "graph_processes_recorder_off_ratio_to_bare",
    "graph_processes_recorder_on_ticks_per_s", "graph_processes_recorder_on_rtf",
    "graph_processes_recorder_on_ratio_to_bare",
    "graph_processes_recorder_on_published", "graph_processes_recorder_on_recorded",
    "two_process_split_ticks_per_s", "two_process_split_rtf", "two_process_split_ratio_to_bare",
    "offline_rtf", "offline_rtf_record_current",
    "peak_rss_mb", "peak_rss_processes_mb", "peak_rss_two_process_split_mb",
    "recorder_published", "recorder_recorded", "recorder_dropped",
    "scale_rate_10k_ticks_per_s", "scale_rate_10k_rtf",
    "scale_vehicles_2_ticks_per_s", "scale_vehicles_2_rtf", "scale_vehicles_2_total_ticks_per_s",
    "testing_startup_s", "testing_overhead_s", "testing_beyond_sim_s",
    "recording_cost_ratio", "sim_command_wall_s", "sim_runner_wall_s", "sim_command_overhead",
    "sim_output_mb", "sim_mcap_command_wall_s", "sim_mcap_output_mb", "report_wall_s",
    "report_vs_sim", "targets_missed", "bench_wall_s",
]


def messages(ticks, ratio):
    """Per the contract: hall, phase_currents, duty, gates every tick; /clock, wheel_speed,
    vehicle_speed, wheel_state, dc_bus, odom, plant_state, speed_ref, current_ref every
    ratio-th tick."""
    return ticks * 4 + (ticks // ratio) * 9


# the run's own limit (the benchmark's children, section 8's run_graph child included), and
# pytest's above it
BENCH_TIMEOUT = 300


@pytest.mark.timeout(BENCH_TIMEOUT + 30)
def test_quick_tiny_run_prints_every_figure(ros_env):
    env = dict(ros_env)
    paths = [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p]
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT)] + paths)
    proc = subprocess.run([sys.executable, "-m", "halfev_ros.tools.bench"] + ARGS, cwd=ROOT,
                          env=env, capture_output=True, text=True, timeout=BENCH_TIMEOUT)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    out = proc.stdout
    for title in ("1. bare middleware limit", "2. full graph", "3. full graph",
                  "two-process split", "4. offline runner", "5. peak memory", "6. scaling",
                  "8. test API start-up", "9. command-line tools", "targets", "figures"):
        assert f"== {title}" in out, title
    figures_part = out.split("== figures ==", 1)[1]
    figures = {}
    for line in figures_part.strip().splitlines():
        name, sep, value = line.partition(": ")
        assert sep and " " not in name, f"not a 'name: value' line: {line!r}"
        figures[name] = float(value)   # every figure is numeric
    missing = [f for f in FIGURES if f not in figures]
    assert not missing, f"figures missing: {missing}"
    for name in FIGURES:
        assert math.isfinite(figures[name]), f"{name} = {figures[name]}"
    # the test API's start-up is part of its call, its ticking part of what is beyond the sim
    assert 0 < figures["testing_startup_s"] < figures["testing_overhead_s"]
    # one PASS/MISS line per target, and the count of misses agrees with them
    targets = out.split("== targets", 1)[1].split("==", 2)[1]
    marks = [line.split()[0] for line in targets.splitlines() if line.strip()]
    # every target but the sweep's (no --sweep) and vehicles_2_speedup (no one-vehicle run)
    assert len(marks) == 14 and set(marks) <= {"PASS", "MISS"}, marks
    assert figures["targets_missed"] == marks.count("MISS")
    # recorder counts against independent expectations from the run sizes (1 round)
    # 0.02 s at 10 kHz and at 5 kHz; 300 bare ticks + 30 warm-up ticks; 0.05 s at 10 kHz
    # a completed graph run: one more plant_state, the end-of-run row
    assert figures["graph_lockstep_recorder_on_published"] == messages(200, 10) + 1
    assert figures["graph_lockstep_5k_recorder_on_published"] == messages(100, 5) + 1
    assert figures["bare_with_recorder_published"] == messages(300 + 30, 10)
    assert figures["graph_processes_recorder_on_published"] == messages(500, 10) + 1
    assert figures["recorder_published"] == sum(figures[f"{k}_published"] for k in (
        "bare_with_recorder", "graph_lockstep_recorder_on", "graph_lockstep_5k_recorder_on",
        "graph_processes_recorder_on"))
    assert (figures["recorder_dropped"]
            == figures["recorder_published"] - figures["recorder_recorded"])
    assert figures["recorder_dropped"] == 0
    # the ratios of section 9 from its own figures (as printed: 3 significant digits)
    assert math.isclose(figures["sim_command_overhead"],
                        figures["sim_command_wall_s"] / figures["sim_runner_wall_s"],
                        rel_tol=0.02)
    assert math.isclose(figures["report_vs_sim"],
                        figures["report_wall_s"] / figures["sim_command_wall_s"], rel_tol=0.02)
    assert 0 < figures["sim_runner_wall_s"] < figures["sim_command_wall_s"]
    # the default output is the npz alone; the bag of --format mcap holds more per row
    assert 0 < figures["sim_output_mb"] < figures["sim_mcap_output_mb"]
    # a graph of two vehicles runs both: the total is twice the per-vehicle rate
    assert math.isclose(figures["scale_vehicles_2_total_ticks_per_s"],
                        2 * figures["scale_vehicles_2_ticks_per_s"], rel_tol=0.01)
