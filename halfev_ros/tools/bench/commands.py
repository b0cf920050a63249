# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Section 9 of ``halfev-bench``: what the command-line tools cost around their own work.

``halfev-sim --scenario S --out DIR`` as a user starts it (a new Python process: imports,
compiled code loaded from the cache, the run, the outputs written) against the runner's
own wall time (``wall_time_s`` of its summary.json) and the size of what it writes by
default (``trajectory.npz``), then ``halfev-report`` on the bag of a ``--format mcap`` run
against the default ``halfev-sim`` command. One run each after an untimed warm-up of
both (the numba cache is filled).
"""

import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from typing import TYPE_CHECKING, Any

from halfev_ros.tools.bench.common import BenchError, progress

if TYPE_CHECKING:
    from halfev_ros.tools.bench.report import Report

WARM_DURATION = 0.05   # s of sim time of the untimed warm-up runs
MB = 1e6


def _command(module: str, *args: str) -> list[str]:
    """A tool as its console script runs it (a new interpreter importing the package)."""
    return [sys.executable, "-m", module, *args]


def _timed(cmd: list[str], limit: float) -> float:
    """Run ``cmd``; its wall time [s]. BenchError naming it when it fails."""
    t0 = time.monotonic()
    proc = subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                          timeout=limit)
    wall = time.monotonic() - t0
    if proc.returncode != 0:
        raise BenchError(f"{' '.join(cmd[2:])}: exit {proc.returncode}: "
                         f"{proc.stderr.strip().splitlines()[-1:] or ''}")
    return wall


def _size(path: str) -> int:
    """Bytes of the files under ``path``."""
    return sum(os.path.getsize(os.path.join(d, f)) for d, _, files in os.walk(path)
               for f in files)


def measure_commands(rep: "Report", scenario: str, vehicle: str | None,
                     limit: float) -> dict[str, Any] | None:
    """The figures of section 9, or None when a command failed (noted in ``rep``)."""
    progress(f"command-line tools: halfev-sim and halfev-report on {scenario}")
    tmp = tempfile.mkdtemp(prefix="halfev_bench_commands_")
    veh = ["--vehicle", vehicle] if vehicle else []
    try:
        warm = os.path.join(tmp, "warm")
        _timed(_command("halfev_ros.tools.sim", "--scenario", scenario, *veh, "--duration",
                        str(WARM_DURATION), "--out", warm, "--format", "mcap"), limit)
        _timed(_command("halfev_ros.tools.report", os.path.join(warm, "bag"), "--out",
                        os.path.join(tmp, "warm_report")), limit)
        out = os.path.join(tmp, "sim")
        sim_wall = _timed(_command("halfev_ros.tools.sim", "--scenario", scenario, *veh,
                                   "--out", out), limit)
        with open(os.path.join(out, "summary.json"), encoding="utf-8") as f:
            runner = float(json.load(f)["wall_time_s"])
        size = _size(out)
        shutil.rmtree(out)
        bagged = os.path.join(tmp, "sim_mcap")
        mcap_wall = _timed(_command("halfev_ros.tools.sim", "--scenario", scenario, *veh,
                                    "--out", bagged, "--format", "mcap"), limit)
        bag_size = _size(bagged)
        report_wall = _timed(_command("halfev_ros.tools.report", os.path.join(bagged, "bag"),
                                      "--out", os.path.join(tmp, "report")), limit)
    except (BenchError, OSError, KeyError, ValueError, subprocess.TimeoutExpired) as exc:
        rep.error("command-line tools", exc)
        return None
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return {"scenario": scenario, "sim_wall_s": sim_wall, "runner_wall_s": runner,
            "output_bytes": size, "sim_mcap_wall_s": mcap_wall, "mcap_output_bytes": bag_size,
            "report_wall_s": report_wall}


def section_commands(rep: "Report", figures: dict[str, Any] | None) -> None:
    """The report lines and figures of section 9."""
    if figures is None:
        return
    rep.section(f"9. command-line tools ({figures['scenario']}, one run each, warm cache)")
    sim = rep.set("sim_command_wall_s", figures["sim_wall_s"])
    runner = rep.set("sim_runner_wall_s", figures["runner_wall_s"])
    overhead = rep.set("sim_command_overhead", sim / runner if runner > 0 else float("nan"))
    size = rep.set("sim_output_mb", figures["output_bytes"] / MB)
    mcap = rep.set("sim_mcap_command_wall_s", figures["sim_mcap_wall_s"])
    mcap_size = rep.set("sim_mcap_output_mb", figures["mcap_output_bytes"] / MB)
    report = rep.set("report_wall_s", figures["report_wall_s"])
    ratio = rep.set("report_vs_sim", report / sim if sim > 0 else float("nan"))
    rep.line(f"halfev-sim: {sim:.2f} s wall, the runner's own {runner:.2f} s "
             f"({overhead:.2f}x); default output {size:.1f} MB")
    rep.line(f"halfev-sim --format mcap: {mcap:.2f} s wall, {mcap_size:.1f} MB")
    rep.line(f"halfev-report on that bag: {report:.2f} s wall ({ratio:.2f}x halfev-sim)")
