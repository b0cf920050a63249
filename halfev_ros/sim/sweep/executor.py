# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Running a sweep on Dask: a ``distributed.LocalCluster`` by default, or an existing cluster.

:func:`prepare` validates every point and opens the output folder (the
points already done, by content hash, are skipped); :func:`run_sweep` hands
the others to Dask one task per distinct point and writes each row as its
task finishes. A failed task (even a lost worker) is a failed row.
"""

import json
import logging
import os
import time
import uuid
from collections import deque
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

from halfev_ros.config.yamlsafe import load_yaml
from halfev_ros.errors import UserError
from halfev_ros.sim.sweep.metrics import select_metrics
from halfev_ros.sim.sweep.point import FAILED, OK, PointTask, run_points
from halfev_ros.sim.sweep.points import Point, build_points
from halfev_ros.sim.sweep.spec import SpecError, SweepSpec, dump_spec, split_key
from halfev_ros.sim.sweep.table import ResultsTable

SPEC_COPY = "spec.yaml"
# current-loop ticks a Dask task should run at least (about 0.3 s of a worker's time:
# the per-task overhead of a few ms then stays near 1 %), see chunk_size
TASK_TICKS = 60000
TASKS_PER_WORKER = 4
# seconds an existing cluster (--scheduler) may take to show its first worker
WORKER_TIMEOUT = 60.0


class SchedulerError(UserError):
    """The Dask scheduler named on the command line cannot be reached."""


@dataclass
class Plan:
    """A validated sweep bound to its output folder."""
    spec: SweepSpec
    out_dir: str
    points: list[Point]
    metrics: list[str]
    table: ResultsTable
    todo: list[Point]          # points to run, one per distinct hash, in sweep order
    skipped: int               # points whose row an earlier run wrote


@dataclass
class Outcome:
    total: int
    skipped: int
    ran: int
    failed: int
    rows: list[dict[str, Any]]
    wall_time: float


def _check_out_dir(spec, out_dir):
    """An output folder holds one spec: refuse another one's results."""
    path = os.path.join(out_dir, SPEC_COPY)
    if not os.path.isfile(path):
        return
    with open(path, encoding="utf-8") as fh:
        stored = json.dumps(load_yaml(fh), sort_keys=True, default=str)
    if stored != spec.canonical():
        raise SpecError(f"{out_dir}: holds the results of another spec ({path}); use another "
                        f"--out, or the same spec to resume")


def prepare(spec: SweepSpec, out_dir: str, retry_failed: bool = False) -> Plan:
    """Validate every point, open the results table and find the points still to run."""
    metrics = select_metrics(spec.metrics, spec.scenario, spec.source)
    points = build_points(spec)
    _check_out_dir(spec, out_dir)
    axis_types = {k: split_key(k, spec.source)[2].type for k in spec.axes}
    table = ResultsTable(out_dir, axis_types, metrics).open()
    dump_spec(spec, os.path.join(out_dir, SPEC_COPY))
    todo, seen, skipped = [], set(), 0
    for p in points:
        row = table.by_hash.get(p.hash)
        if row is not None and (row["status"] == OK or not retry_failed):
            skipped += 1
        elif p.hash not in seen:
            todo.append(p)
            seen.add(p.hash)
    return Plan(spec, out_dir, points, metrics, table, todo, skipped)


def bag_dir(out_dir: str, point: Point) -> str:
    name = f"point_{point.index:05d}_{point.hash[:12]}"
    return os.path.abspath(os.path.join(out_dir, "bags", name))


def task_of(plan: Plan, point: Point) -> PointTask:
    spec = plan.spec
    bag = bag_dir(plan.out_dir, point) if spec.bags else None
    return PointTask(point.hash, point.config, spec.duration, tuple(plan.metrics),
                     spec.settling_band_kmh, bag, spec.controller)


def row_of(plan: Plan, point: Point, part: Mapping[str, Any]) -> dict[str, Any]:
    """A full table row: a failed point has NaN metrics."""
    row = {"point": point.index, "hash": point.hash, **point.values}
    row.update({m: float("nan") for m in plan.metrics})
    row.update(part)
    return row


def default_workers() -> int:
    """One single-threaded worker per core this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


# The local cluster's settings for compute-only points:
# - the workers' statistical profiler samples every thread's stack every 10 ms (one
#   comparison with halfev-sweep bench, one worker, gave 14 % -> 8 % overhead against the
#   same point run bare; repeated runs scatter by +-5 %);
# - Dask starts its workers with MALLOC_TRIM_THRESHOLD_=65536, which also fixes glibc's
#   mmap threshold: each point's larger numpy arrays are mapped and unmapped anew, about 490
#   page faults a short_test point on a worker against none without it (a few ms of its
#   about 60 ms, within the scatter of CPU time a point here). None drops the variable;
#   one the user set is inherited.
WORKER_CONFIG = {"distributed.worker.profile.enabled": False,
                 "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None}


@contextmanager
def dask_client(workers: int | None = None, scheduler: str | None = None) -> Iterator[Any]:
    """A ``distributed.Client``: of ``scheduler`` (an address) or of a new LocalCluster."""
    from distributed import Client, LocalCluster
    if scheduler:
        try:
            client = Client(scheduler, timeout="10s")
        except (OSError, TimeoutError) as exc:
            raise SchedulerError(f"--scheduler {scheduler}: cannot connect ({exc})") from None
        try:
            try:
                client.wait_for_workers(1, timeout=WORKER_TIMEOUT)
            except TimeoutError:
                raise SchedulerError(f"--scheduler {scheduler}: no worker joined within "
                                     f"{WORKER_TIMEOUT:g} s") from None
            yield client
        finally:
            client.close()
        return
    # a free port for the scheduler's HTTP server: other clusters may hold the default one.
    # Quiet logs: a failure of a point or of its worker comes back as the point's row, and
    # at shutdown the workers may log harmless closed-connection errors
    import dask
    with dask.config.set(WORKER_CONFIG):
        cluster = LocalCluster(n_workers=workers or default_workers(), threads_per_worker=1,
                               processes=True, dashboard_address=":0",
                               silence_logs=logging.CRITICAL)
    try:
        with Client(cluster) as client:
            yield client
    finally:
        cluster.close()


def _failed_part(exc):
    """The row part of a task that did not return (e.g. its worker died, KilledWorker)."""
    reason = " ".join(f"task failed: {type(exc).__name__}: {exc}".split())
    return {"status": FAILED, "error": reason, "bag": "", "wall_time_s": float("nan")}


def chunk_size(plan: Plan, n_workers: int) -> int:
    """Points per Dask task: short points are grouped so that a task runs about
    TASK_TICKS current-loop ticks, keeping at least TASKS_PER_WORKER tasks per worker
    (the last tasks of a sweep still spread over every worker)."""
    spec = plan.spec
    duration = spec.duration if spec.duration is not None else spec.scenario.duration
    ticks = duration * max(p.config["plant"]["current_loop_rate"] for p in plan.todo)
    by_size = max(1, int(TASK_TICKS // max(ticks, 1.0)))
    by_count = max(1, len(plan.todo) // (TASKS_PER_WORKER * max(n_workers, 1)))
    return min(by_size, by_count)


def execute(plan: Plan, client: Any,
            progress: Callable[[int, int, int], object] | None = None) -> Outcome:
    """Run the plan's points on ``client``; every finished task's points are rows at once.

    A task whose worker died (``KilledWorker``: a segfault, the OOM killer) may have died
    for another task on the same worker: its points run again one at a time, each alone in
    its task, so only the point that kills a worker running it alone is a failed row."""
    from distributed import KilledWorker, as_completed
    t0 = time.perf_counter()
    failed = done = 0
    points: dict[str, list[Point]] = {}
    futures: list[Any] = []
    alone: deque[Point] = deque()   # points of killed tasks, to run one by one
    retries: set[str] = set()        # keys of the single-point retries
    if plan.todo:
        # the scenario goes with every task (a few kB pickled, at most 30 kB for a drive
        # cycle): scattered data lives only on the workers, so a worker that dies takes it
        # along and every task still waiting for it is cancelled, not just the dead one's
        scenario = plan.spec.scenario
        n = chunk_size(plan, len(client.scheduler_info()["workers"]))
        # a key per run: a long-lived cluster must not hand back an earlier run's result
        token = uuid.uuid4().hex[:8]
        for i in range(0, len(plan.todo), n):
            chunk = plan.todo[i:i + n]
            fut = client.submit(run_points, [task_of(plan, p) for p in chunk], scenario,
                                key=f"halfev-points-{chunk[0].hash[:16]}-{token}")
            points[fut.key] = chunk
            futures.append(fut)
    pending: Any = as_completed(futures) if futures else None

    def retry_next():
        point = alone.popleft()
        fut = client.submit(run_points, [task_of(plan, point)], plan.spec.scenario,
                            key=f"halfev-alone-{point.hash[:16]}-{uuid.uuid4().hex[:8]}")
        points[fut.key] = [point]
        retries.add(fut.key)
        pending.add(fut)
    try:
        for fut in pending or ():
            chunk = points.pop(fut.key)
            try:
                parts = fut.result()
            except KilledWorker as exc:
                fut.release()
                if fut.key not in retries:   # perhaps another task's victim: again, alone
                    idle = not any(k in retries for k in points)
                    alone.extend(chunk)
                    if idle:
                        retry_next()
                    continue
                parts = [_failed_part(exc)] * len(chunk)
            except Exception as exc:  # noqa: BLE001 - a lost task is a failed row
                parts = [_failed_part(exc)] * len(chunk)
            fut.release()
            if fut.key in retries and alone:
                retry_next()
            for point, part in zip(chunk, parts, strict=False):
                plan.table.add(row_of(plan, point, part))
                failed += part["status"] != OK
            done += len(chunk)
            if progress is not None:
                progress(done, len(plan.todo), failed)
    finally:
        rows = plan.table.close(plan.points)
    return Outcome(len(plan.points), plan.skipped, done, failed, rows,
                   time.perf_counter() - t0)

