# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""``--verify-graph``: sweep points re-run through the ROS graph in lockstep, this process.

For each point the spec is expanded again and the point found by its content
hash (so the inputs are exactly the row's); the in-process graph records its
``plant_state``, which must equal the offline run's bit for bit. At the
sweep's own duration the offline re-run's metrics must also equal the row's.
"""

import math
import os
import sys
import tempfile
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any, TextIO

import numpy as np
import numpy.typing as npt

from halfev_ros.sim.runner import run
from halfev_ros.sim.sweep.metrics import run_metrics
from halfev_ros.sim.sweep.points import build_points

# wall-time limit [s] of one graph run
WALL_LIMIT = 1800.0

if TYPE_CHECKING:
    from halfev_ros.config.params import Config
    from halfev_ros.config.scenario import Scenario
    from halfev_ros.sim.sweep.points import Point
    from halfev_ros.sim.sweep.spec import SweepSpec


def _same(a: object, b: object) -> bool:
    return a == b or (isinstance(a, float) and isinstance(b, float)
                      and math.isnan(a) and math.isnan(b))


def graph_plant_state(config: "Config", scenario: "Scenario", duration: float, bag_dir: str,
                      controller: Mapping[str, type] | None = None) -> npt.NDArray[np.float64]:
    """The ``plant_state`` array a lockstep in-process graph run records; with
    ``controller`` ({role: law class}) those laws in their roles."""
    from halfev_ros.rosenv import apply_safe_defaults
    apply_safe_defaults()
    if controller is not None:
        return _law_plant_state(config, scenario, duration, bag_dir, controller)
    from halfev_ros.graph.inprocess import InProcessGraph
    from halfev_ros.graph.params import node_parameters, recorder_parameters
    from halfev_ros.io import bag
    vehicles = [("/", node_parameters(config, scenario, duration=duration, record=True))]
    recs = [("/", recorder_parameters(config, scenario, bag_dir))]
    graph = InProcessGraph(vehicles, recs)
    try:
        failed = graph.spin(wall_limit=WALL_LIMIT)
    finally:
        graph.shutdown()
    if failed:
        raise RuntimeError("graph node(s) failed: " + "; ".join(
            f"{n.get_name()}: {getattr(n, 'failure', n.exit_code)}" for n in failed))
    return bag.read_arrays(bag_dir, "/plant_state").data


def _law_plant_state(config: "Config", scenario: "Scenario", duration: float, bag_dir: str,
                     controller: Mapping[str, type]) -> npt.NDArray[np.float64]:
    from halfev_ros.testing import controller_node
    from halfev_ros.testing.graphrun import run_config
    nodes = {role: controller_node(cls, role) for role, cls in controller.items()}
    run = run_config(config, scenario, nodes=nodes,
                     duration=duration, record=bag_dir, namespace="/", wall_limit=WALL_LIMIT)
    if run.exit_status:
        raise RuntimeError("graph node(s) failed: " + "; ".join(run.failures))
    return np.column_stack(list(run.topic("plant_state")[1].values()))


def verify_point(spec: "SweepSpec", point: "Point", row: Mapping[str, Any],
                 duration: float | None, work_dir: str) -> tuple[bool, str]:
    """(equal, message) of one point: graph vs offline, and offline vs the row."""
    sweep_duration = spec.duration or spec.scenario.duration
    duration = duration or sweep_duration
    from halfev_ros.laws import laws_of_spec
    law = laws_of_spec(spec.controller)
    res = run(point.config, spec.scenario, duration, record_current=True, controller=law)
    from halfev_ros.config.params import Config
    config = point.config
    assert isinstance(config, Config)      # points.Point holds a validated Config
    state = graph_plant_state(config, spec.scenario, duration,
                              os.path.join(work_dir, f"point_{point.index}"), law)
    expected = res.published_state   # the tick rows and the end-of-run row, as published
    if state.shape != expected.shape or not np.array_equal(state, expected):
        n_diff = int(np.sum(state != expected)) if state.shape == expected.shape else -1
        return False, (f"graph plant_state differs from the offline run (shape {state.shape} vs "
                       f"{expected.shape}, {n_diff} values differ)")
    if duration != sweep_duration:
        return True, f"graph equals the offline run over {duration:g} s"
    values = run_metrics(res, spec.settling_band_kmh)
    wrong = [k for k in values if k in row and not _same(float(row[k]), values[k])]
    if wrong:
        return False, f"the offline re-run's metrics differ from the row: {wrong}"
    return True, f"graph equals the offline run and the row ({duration:g} s)"


def verify_rows(spec: "SweepSpec", rows: Sequence[Mapping[str, Any]],
                duration: float | None = None, stream: TextIO = sys.stdout) -> int:
    """Verify every row; prints one line per point, returns 0 if all are equal, else 1."""
    by_hash = {p.hash: p for p in build_points(spec)}
    bad = 0
    with tempfile.TemporaryDirectory(prefix="halfev_sweep_verify_") as work:
        for row in rows:
            point = by_hash.get(row["hash"])
            if point is None:
                equal, msg = False, "the spec no longer yields this row's inputs (hash unknown)"
            else:
                try:
                    equal, msg = verify_point(spec, point, row, duration, work)
                except (RuntimeError, TimeoutError) as exc:
                    equal, msg = False, str(exc)
            bad += not equal
            print(f"verify-graph: point {row['point']}: {'OK' if equal else 'DIFFERENT'}: {msg}",
                  file=stream)
    print(f"verify-graph: {len(rows) - bad} of {len(rows)} points equal", file=stream)
    return 1 if bad else 0
