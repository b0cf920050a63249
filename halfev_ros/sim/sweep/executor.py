"""Running a sweep on Dask: a ``distributed.LocalCluster`` by default, or an existing cluster.

:func:`prepare` validates every point and opens the output folder (the
points already done, by content hash, are skipped); :func:`run_sweep` hands
the others to Dask one task per distinct point and writes each row as its
task finishes. A failed task (even a lost worker) is a failed row.
"""

from contextlib import contextmanager
from dataclasses import dataclass
import json
import logging
import os
import time
import uuid

import yaml

from halfev_ros.errors import UserError
from halfev_ros.sim.sweep.metrics import select_metrics
from halfev_ros.sim.sweep.point import FAILED, OK, PointTask, run_point
from halfev_ros.sim.sweep.points import build_points
from halfev_ros.sim.sweep.spec import SpecError, dump_spec, split_key
from halfev_ros.sim.sweep.table import ResultsTable

SPEC_COPY = "spec.yaml"


class SchedulerError(UserError):
    """The Dask scheduler named on the command line cannot be reached."""


@dataclass
class Plan:
    """A validated sweep bound to its output folder."""
    spec: object
    out_dir: str
    points: list
    metrics: list
    table: ResultsTable
    todo: list                 # points to run, one per distinct hash, in sweep order
    skipped: int               # points whose row an earlier run wrote


@dataclass
class Outcome:
    total: int
    skipped: int
    ran: int
    failed: int
    rows: list
    wall_time: float


def _check_out_dir(spec, out_dir):
    """An output folder holds one spec: refuse another one's results."""
    path = os.path.join(out_dir, SPEC_COPY)
    if not os.path.isfile(path):
        return
    with open(path, encoding="utf-8") as fh:
        stored = json.dumps(yaml.safe_load(fh), sort_keys=True, default=str)
    if stored != spec.canonical():
        raise SpecError(f"{out_dir}: holds the results of another spec ({path}); use another "
                        f"--out, or the same spec to resume")


def prepare(spec, out_dir, retry_failed=False):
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


def bag_dir(out_dir, point):
    name = f"point_{point.index:05d}_{point.hash[:12]}"
    return os.path.abspath(os.path.join(out_dir, "bags", name))


def task_of(plan, point):
    spec = plan.spec
    bag = bag_dir(plan.out_dir, point) if spec.bags else None
    return PointTask(point.hash, point.config, spec.duration, tuple(plan.metrics),
                     spec.settling_band_kmh, bag)


def row_of(plan, point, part):
    """A full table row: a failed point has NaN metrics."""
    row = {"point": point.index, "hash": point.hash, **point.values}
    row.update({m: float("nan") for m in plan.metrics})
    row.update(part)
    return row


def default_workers():
    """One single-threaded worker per core this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


@contextmanager
def dask_client(workers=None, scheduler=None):
    """A ``distributed.Client``: of ``scheduler`` (an address) or of a new LocalCluster."""
    from distributed import Client, LocalCluster
    if scheduler:
        try:
            client = Client(scheduler, timeout="10s")
        except (OSError, TimeoutError) as exc:
            raise SchedulerError(f"--scheduler {scheduler}: cannot connect ({exc})") from None
        try:
            yield client
        finally:
            client.close()
        return
    # a free port for the scheduler's HTTP server: other clusters may hold the default one.
    # Quiet logs: a failure of a point or of its worker comes back as the point's row, and
    # at shutdown the workers may log harmless closed-connection errors
    cluster = LocalCluster(n_workers=workers or default_workers(), threads_per_worker=1,
                           processes=True, dashboard_address=":0",
                           silence_logs=logging.CRITICAL)
    try:
        with Client(cluster) as client:
            yield client
    finally:
        cluster.close()


def _failed_part(exc):
    return {"status": FAILED, "error": f"task failed: {type(exc).__name__}: {exc}".strip(),
            "bag": "", "wall_time_s": float("nan")}


def execute(plan, client, progress=None):
    """Run the plan's points on ``client``; every finished point is a row at once."""
    from distributed import as_completed
    t0 = time.perf_counter()
    failed = 0
    scenario = client.scatter(plan.spec.scenario, broadcast=True, hash=False)
    # a key per run: a long-lived cluster must not hand back an earlier run's result
    token = uuid.uuid4().hex[:8]
    points, futures = {}, []
    for p in plan.todo:
        fut = client.submit(run_point, task_of(plan, p), scenario,
                            key=f"halfev-point-{p.hash[:16]}-{token}")
        points[fut.key] = p
        futures.append(fut)
    done = 0
    try:
        for fut in as_completed(futures):
            point = points[fut.key]
            try:
                part = fut.result()
            except Exception as exc:  # noqa: BLE001 - a lost task is a failed row
                part = _failed_part(exc)
            fut.release()
            plan.table.add(row_of(plan, point, part))
            done += 1
            failed += part["status"] != OK
            if progress is not None:
                progress(done, len(plan.todo), failed)
    finally:
        rows = plan.table.close(plan.points)
    return Outcome(len(plan.points), plan.skipped, done, failed, rows,
                   time.perf_counter() - t0)

