# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Several vehicles as ``halfev-launch`` runs them: each vehicle's graph in a process of its own.

Every vehicle process (``--role vehicle``, :func:`.graphcases.role_vehicle`) loads the
compiled code and DDS with an untimed run first, says ``ready`` and starts its timed run
when the benchmark says ``go`` to all of them; the ticks of all vehicles count over the
window from the first plant's start to the last one's finish (the steady clock is one
for all processes).
"""

import json
import os
import shutil
import subprocess
import sys
import tempfile
from typing import TYPE_CHECKING, Any

from halfev_ros.tools.bench.common import RESULT_TAG, BenchError, bench_command, tail

if TYPE_CHECKING:
    from halfev_ros.tools.bench.common import Case, Result

READY = "ready"
GO = "go\n"
# s a vehicle process may take for its warm-up and its DDS start, beyond the run's limit
START_MARGIN = 120.0


def _vehicle_spec(case: "Case", index: int) -> str:
    return json.dumps({**case, "index": index})


def _read_result(proc: subprocess.Popen, label: str, log: str) -> dict[str, Any]:
    for line in proc.stdout or ():
        if line.startswith(RESULT_TAG):
            result: dict[str, Any] = json.loads(line[len(RESULT_TAG):])
            if "error" in result:
                raise BenchError(f"{label}: {result['error']}")
            return result
    raise BenchError(f"{label} (status {proc.wait()}) gave no result: {tail(log)}")


def run_vehicle_processes(case: "Case") -> "Result":
    """One run of ``case["vehicles"]`` vehicle processes; ticks/s per vehicle is the ticks
    of all over the common window, divided by the number of vehicles."""
    n = case["vehicles"]
    procs: list[tuple[subprocess.Popen, str]] = []
    logs = tempfile.mkdtemp(prefix="halfev_bench_vehicles_")
    try:
        for i in range(n):
            path = os.path.join(logs, f"vehicle_{i + 1}.log")
            with open(path, "w", encoding="utf-8") as err:
                procs.append((subprocess.Popen(
                    bench_command("--role", "vehicle", "--spec", _vehicle_spec(case, i)),
                    stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=err, text=True),
                    path))
        for i, (proc, log) in enumerate(procs):
            line = proc.stdout.readline() if proc.stdout else ""
            if line.strip() != READY:
                raise BenchError(f"vehicle process {i + 1} did not start (status "
                                 f"{proc.poll()}): {line.strip() or tail(log)}")
        for proc, _ in procs:
            if proc.stdin:
                proc.stdin.write(GO)
                proc.stdin.flush()
        results = [_read_result(proc, f"vehicle process {i + 1}", log)
                   for i, (proc, log) in enumerate(procs)]
    finally:
        for proc, log in procs:
            try:
                proc.wait(timeout=case["wall_limit"] + START_MARGIN)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
            if proc.returncode:
                sys.stderr.write(tail(log))
        shutil.rmtree(logs, ignore_errors=True)
    window = max(r["end"] for r in results) - min(r["start"] for r in results)
    total = sum(r["ticks"] for r in results) / window
    return {"ticks_per_s": total / n, "rtf": total / n / case["current_rate"]}

