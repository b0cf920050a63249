# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Sweep throughput: points per second with 1 and 2 Dask workers, and the per-point overhead.

:func:`throughput` runs the same ``points``-point grid (speed PI gain values)
on a local cluster of each size, after every worker has run one short warm-up
point (so numba's compile or cache load is not counted), and as a bare
reference calls the point function in this process one point after another (its passes
alternate with the 1-worker cluster's).
The overhead is what a 1-worker sweep spends per point beyond the bare call:
task dispatch, result transfer and writing the row; ``dispatch_overhead_pct``
compares the sweep's wall time with the points' own time on the worker.
"""

import os
import tempfile
import time
from collections.abc import Iterable, Mapping
from typing import Any

from halfev_ros.sim.sweep.executor import dask_client, execute, prepare
from halfev_ros.sim.sweep.point import PointTask, run_point
from halfev_ros.sim.sweep.spec import SweepSpec, parse_spec

# sim time [s] of the warm-up point each worker runs before the clock starts
WARMUP_DURATION = 0.01


def bench_spec(scenario: str = "short_test", points: int = 32,
               duration: float | None = None) -> SweepSpec:
    """A grid of ``points`` distinct speed-PI gains on ``scenario``."""
    kp = [40.0 + 40.0 * i / max(points - 1, 1) for i in range(points)]
    base: dict[str, Any] = {"scenario": scenario}
    if duration is not None:
        base["duration"] = duration
    return parse_spec({"base": base, "grid": {"speed_pi.kp": kp}}, f"bench ({scenario})")


def _warm_up(task, scenario):
    run_point(task, scenario)
    return os.getpid()


def _point_tasks(plan):
    """The plan's points as the tasks the bare reference runs."""
    return [PointTask(p.hash, p.config, plan.spec.duration, tuple(plan.metrics),
                      plan.spec.settling_band_kmh) for p in plan.points]


def _bare_pass(tasks, scenario):
    """Seconds per point of one pass of the point function called in this process."""
    t0 = time.perf_counter()
    for task in tasks:
        run_point(task, scenario)
    return (time.perf_counter() - t0) / len(tasks)


def _on_cluster(spec, n_workers, out_dir, repeat, bare=None):
    """The fastest of ``repeat`` runs of the whole sweep on one warm ``n_workers`` cluster
    (each into a fresh folder, so nothing is skipped). ``bare``: a callable run before each
    pass (the bare reference's pass), so a load change on the machine reaches both alike."""
    with dask_client(n_workers) as client:
        client.wait_for_workers(n_workers)
        best = None
        for k in range(repeat):
            plan = prepare(spec, os.path.join(out_dir, str(k)))
            if best is None:
                first = plan.points[0]
                warm = PointTask(first.hash, first.config, WARMUP_DURATION, (), 0.5)
                client.run(_warm_up, warm, spec.scenario)
            if bare is not None:
                bare()
            outcome = execute(plan, client)
            if best is None or outcome.wall_time < best.wall_time:
                best = outcome
        return best


def throughput(scenario: str = "short_test", points: int = 32, workers: Iterable[int] = (1, 2),
               duration: float | None = None, repeat: int = 2) -> dict[str, Any]:
    """Sweep throughput figures (a dict; see the module docstring).

    :param points: points per sweep (the same grid for every worker count)
    :param workers: the local cluster sizes to measure
    :param duration: sim time [s] of a point, default the scenario's
    :param repeat: passes of every measurement; the fastest counts (load on a shared
        machine only ever slows a pass down). The bare passes alternate with the 1-worker
        ones, so the per-point overhead compares passes made side by side
    """
    spec = bench_spec(scenario, points, duration)
    w: dict[int, dict[str, Any]] = {}
    out: dict[str, Any] = {"scenario": scenario, "points": points, "repeat": repeat,
                           "workers": w}
    with tempfile.TemporaryDirectory(prefix="halfev_sweep_bench_") as tmp:
        tasks = _point_tasks(prepare(spec, os.path.join(tmp, "bare")))
        run_point(PointTask(tasks[0].hash, tasks[0].config, WARMUP_DURATION, (), 0.5),
                  spec.scenario)
        bare_passes: list[float] = []

        def bare() -> None:
            bare_passes.append(_bare_pass(tasks, spec.scenario))

        for n in workers:
            o = _on_cluster(spec, n, os.path.join(tmp, f"w{n}"), repeat,
                            bare if n == 1 else None)
            in_points = sum(r["wall_time_s"] for r in o.rows)
            out["workers"][n] = {"wall_s": o.wall_time, "points_per_s": points / o.wall_time,
                                 "point_time_s": in_points, "failed": o.failed}
        if not bare_passes:
            bare_passes = [_bare_pass(tasks, spec.scenario) for _ in range(repeat)]
        out["bare_point_s"] = min(bare_passes)
    if 1 in w:
        per_point = w[1]["wall_s"] / points
        out["overhead_pct"] = 100.0 * (per_point - out["bare_point_s"]) / out["bare_point_s"]
        # the same against the points' own time on the worker: immune to a load change
        # between the bare and the cluster measurement
        in_points = w[1]["point_time_s"]
        out["dispatch_overhead_pct"] = 100.0 * (w[1]["wall_s"] - in_points) / in_points
    if 1 in w and 2 in w:
        out["speedup_2_vs_1"] = w[2]["points_per_s"] / w[1]["points_per_s"]
    return out


def format_throughput(fig: Mapping[str, Any]) -> str:
    lines = [f"sweep throughput, {fig['points']} points of {fig['scenario']}: bare point "
             f"{fig['bare_point_s'] * 1e3:.1f} ms"]
    for n, w in fig["workers"].items():
        lines.append(f"  {n} worker(s): {w['points_per_s']:.2f} points/s "
                     f"({w['wall_s']:.2f} s, {w['failed']} failed)")
    if "overhead_pct" in fig:
        lines.append(f"  per-point overhead (1 worker vs bare): {fig['overhead_pct']:.1f} %; "
                     f"wall vs the points' time on the worker: "
                     f"{fig['dispatch_overhead_pct']:.1f} %")
    if "speedup_2_vs_1" in fig:
        lines.append(f"  2 workers vs 1: {fig['speedup_2_vs_1']:.2f}x")
    return "\n".join(lines)
