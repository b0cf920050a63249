# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Section 8 of ``halfev-bench``: start-up of a short ``halfev_ros.testing.run_graph`` run.

Measured in a child process of its own (``python -m halfev_ros.tools.bench.startup``)
after one untimed warm-up run there (the numba cache is loaded, DDS is up), as an
integration test sees it: the wall time from the call to the plant's first tick
(graph built, nodes brought up, start handshake), and the call's wall time beyond
the sim time and beyond the ticking (start-up, drain of the recorder, shut-down).
"""

import json
import os
import statistics
import subprocess
import sys
import tempfile
from typing import TYPE_CHECKING, Any

from halfev_ros.tools.bench.common import PROG, RESULT_TAG, BenchError, bench_ns, progress, tail

if TYPE_CHECKING:
    from halfev_ros.tools.bench.report import Report

SCENARIO = "short_test"
WARM_DURATION = 0.01   # s of sim time of the untimed warm-up run
RUN_DURATION = 0.2     # s of sim time of a timed run (a short test's; less with --sim-time)
FIGURES = ("startup_s", "overhead_s", "beyond_sim_s", "wall_s")


def measure_startup(rep: "Report", repeats: int, wall_limit: float,
                    duration: float = RUN_DURATION) -> dict[str, Any] | None:
    """{figure: [value per run]} of :data:`FIGURES` for runs of ``duration`` [s] of sim
    time, or None when the child failed."""
    progress(f"test API start-up: {repeats} short run_graph run(s) of {duration:g} s")
    with tempfile.NamedTemporaryFile("w+", prefix="halfev_bench_startup_", suffix=".log",
                                     delete=False) as err:
        path = err.name
    try:
        with open(path, "w", encoding="utf-8") as err:
            proc = subprocess.run([sys.executable, "-m", "halfev_ros.tools.bench.startup",
                                   str(repeats), str(duration)], stdout=subprocess.PIPE,
                                  stderr=err, text=True, timeout=wall_limit * (repeats + 1))
        for line in proc.stdout.splitlines():
            if line.startswith(RESULT_TAG):
                return dict(json.loads(line[len(RESULT_TAG):]), duration=duration)
        raise BenchError(f"start-up child (status {proc.returncode}) gave no result: "
                         f"{tail(path)}")
    except (BenchError, subprocess.TimeoutExpired) as exc:
        rep.error("test API start-up", exc)
        return None
    finally:
        os.unlink(path)


def section_startup(rep: "Report", figures: dict[str, Any] | None) -> None:
    """The report lines and figures of section 8."""
    if figures is None:
        return
    rep.section(f"8. test API start-up (halfev_ros.testing.run_graph, {SCENARIO}, "
                f"{figures['duration']:g} s of sim time, warm cache)")
    med = {k: statistics.median(figures[k]) for k in FIGURES}
    rep.set("testing_startup_s", med["startup_s"])
    rep.set("testing_overhead_s", med["overhead_s"])
    rep.set("testing_beyond_sim_s", med["beyond_sim_s"])
    rep.line(f"call to first tick {med['startup_s']:.2f} s, wall time beyond the ticking "
             f"{med['overhead_s']:.2f} s, beyond the sim time {med['beyond_sim_s']:.2f} s, "
             f"whole call {med['wall_s']:.2f} s (medians of {len(figures['wall_s'])} run(s))")


def child(repeats: int, duration: float) -> int:
    """The runs of :func:`measure_startup`, in this process; prints one result line."""
    from halfev_ros.testing import run_graph
    ns = bench_ns("startup")
    warm = run_graph(SCENARIO, duration=WARM_DURATION, namespace=ns)
    warm.close()
    out: dict[str, list[float]] = {k: [] for k in FIGURES}
    for _ in range(repeats):
        run = run_graph(SCENARIO, duration=duration, namespace=ns)
        run.close()
        if run.exit_status:
            print(f"{PROG}: start-up run failed: {'; '.join(run.failures)}", file=sys.stderr)
            return 1
        out["startup_s"].append(run.startup_s)
        out["overhead_s"].append(run.overhead_s)
        out["beyond_sim_s"].append(run.wall_time_s - run.sim_time)
        out["wall_s"].append(run.wall_time_s)
    print(RESULT_TAG + json.dumps(out), flush=True)
    return 0


if __name__ == "__main__":
    from halfev_ros.tools.bench.common import prepare_environment
    prepare_environment()
    raise SystemExit(child(int(sys.argv[1]), float(sys.argv[2])))
