# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""One sweep point on a worker: the offline run, its metrics, optionally its bag.

Runs where the executor puts it (a Dask worker process, or this process for
the benchmark's bare reference). Everything it needs travels with the task,
so a worker needs only the package installed. It never raises: a diverged or
failed run is a row with its reason.
"""

import os
import shutil
import time
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

from halfev_ros.config.params import Config
from halfev_ros.config.scenario import Scenario
from halfev_ros.laws import laws_of_spec
from halfev_ros.model.faults import DivergenceError
from halfev_ros.sim.runner import run
from halfev_ros.sim.sweep.metrics import run_metrics

OK, DIVERGED, FAILED = "ok", "diverged", "failed"


@dataclass
class PointTask:
    """What a worker needs for one point (the scenario travels separately, once per worker)."""
    hash: str
    config: Config
    duration: float | None    # s of sim time, None: the scenario's
    metrics: tuple[str, ...]  # metric columns to keep
    settling_band_kmh: float
    bag_dir: str | None = None    # write the run's bag there (a path the worker can write)
    controller: str | None = None   # "role=pkg.module:Class": a law (halfev_ros.laws),
                                    # imported on the worker


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def run_point(task: PointTask, scenario: Scenario) -> dict[str, Any]:
    """The row part a run yields: status, error, metrics, wall_time_s [s], bag."""
    wall0 = time.perf_counter()
    row: dict[str, Any] = {"status": OK, "error": "", "bag": ""}
    try:
        res = run(task.config, scenario, task.duration, record_current=True,
                  controller=laws_of_spec(task.controller))
        values = run_metrics(res, task.settling_band_kmh)
        row.update({k: values[k] for k in task.metrics})
        if task.bag_dir:
            from halfev_ros.sim.bag import write_bag
            # a bag left by an interrupted earlier run of this very point
            shutil.rmtree(task.bag_dir, ignore_errors=True)
            os.makedirs(os.path.dirname(task.bag_dir), exist_ok=True)
            write_bag(res, task.bag_dir)
            row["bag"] = task.bag_dir
    except DivergenceError as exc:
        row.update(status=DIVERGED, error=_one_line(exc))
    except Exception as exc:  # noqa: BLE001 - any failure of a point is its row, not the sweep's
        row.update(status=FAILED, error=_one_line(exc))
    row["wall_time_s"] = time.perf_counter() - wall0
    return row


def run_points(tasks: Iterable[PointTask], scenario: Scenario) -> list[dict[str, Any]]:
    """:func:`run_point` for each of ``tasks`` in turn (one Dask task for several short
    points: the task overhead is paid once)."""
    return [run_point(task, scenario) for task in tasks]
