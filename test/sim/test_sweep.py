# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""halfev-sweep: spec checks, point expansion, a real 2-worker Dask sweep, resume, report.

The sweep tests run a real ``distributed.LocalCluster`` with two worker
processes (no mock); its rows must equal what ``halfev-sim`` prints for the
same ``--set`` values.
"""

import io
import json
import math
import os
import platform

import numpy as np
import pytest
import yaml

from halfev_ros.sim.sweep import points as points_mod
from halfev_ros.sim.sweep.executor import dask_client, execute, prepare
from halfev_ros.sim.sweep.metrics import metric_names, settling_time
from halfev_ros.sim.sweep.points import build_points
from halfev_ros.sim.sweep.spec import load_spec, parse_spec
from halfev_ros.sim.sweep.table import ResultsTable, read_results
from halfev_ros.tools import sim as halfev_sim
from halfev_ros.tools import sweep as halfev_sweep
from halfev_ros.tools.sweep.figures import pareto_front

GRID = {"speed_pi.kp": [40, 60], "speed_pi.ki": [300, 400]}
SMALLEST = {"base": {"scenario": "short_test"}, "grid": GRID}


def _write(path, data):
    with open(path, "w", encoding="utf-8") as fh:
        yaml.safe_dump(data, fh)
    return str(path)


def _same(a, b):
    """Equal, or both without a value (NaN in the table, null in halfev-sim's JSON)."""
    b = math.nan if b is None else b
    return a == b or (math.isnan(a) and math.isnan(b))


@pytest.fixture(scope="module")
def grid_sweep(tmp_path_factory):
    """The smallest spec (a 2 x 2 grid on short_test) run by the command line on a real
    LocalCluster of 2 worker processes."""
    tmp = tmp_path_factory.mktemp("sweep")
    spec_path = _write(tmp / "smallest.yaml", SMALLEST)
    out = str(tmp / "out")
    assert halfev_sweep.main([spec_path, "--out", out, "--workers", "2"]) == 0
    return spec_path, out


@pytest.mark.graph
def test_grid_rows_equal_halfev_sim_runs(grid_sweep, tmp_path, capsys):
    spec_path, out = grid_sweep
    table = read_results(out)
    assert sorted(zip(table["speed_pi.kp"], table["speed_pi.ki"], strict=False)) == [
        (40.0, 300.0), (40.0, 400.0), (60.0, 300.0), (60.0, 400.0)]
    assert table["point"] == [0, 1, 2, 3] and set(table["status"]) == {"ok"}
    for i in range(4):
        kp, ki = table["speed_pi.kp"][i], table["speed_pi.ki"][i]
        sim_out = tmp_path / f"sim_{i}"
        capsys.readouterr()
        rc = halfev_sim.main(["--scenario", "short_test", "--set", f"speed_pi.kp={kp:g}",
                              "--set", f"speed_pi.ki={ki:g}", "--out", str(sim_out),
                              "--format", "npz", "--json"])
        assert rc == 0
        s = json.loads((sim_out / "summary.json").read_text())
        for key in ("peak_slip", "peak_pair_current_A", "peak_phase_current_A",
                    "energy_net_Wh", "energy_drawn_Wh", "Wh_per_km", "distance_m",
                    "duty_saturation_share"):
            assert _same(table[key][i], s[key]), key
        for seg in s["segments"]:
            for key in ("mean_abs_speed_error_kmh", "max_abs_speed_error_kmh", "overshoot_kmh",
                        "peak_slip", "settled_max_wheel_speed_error_kmh",
                        "duty_saturation_share"):
                assert _same(table[f"seg.{seg['name']}.{key}"][i], seg[key]), (seg["name"], key)
    # the CSV holds the same rows as the Parquet file
    with open(os.path.join(out, "results.csv"), encoding="utf-8") as fh:
        header = fh.readline().strip().split(",")
        lines = fh.read().splitlines()
    assert len(lines) == 4 and "speed_pi.kp" in header and "wall_time_s" in header
    col = header.index("seg.accelerate.mean_abs_speed_error_kmh")
    assert [float(x.split(",")[col]) for x in lines] == \
        table["seg.accelerate.mean_abs_speed_error_kmh"]


@pytest.mark.graph
def test_resume_skips_every_done_point(grid_sweep, capsys):
    spec_path, out = grid_sweep
    plan = prepare(load_spec(spec_path), out)
    assert plan.skipped == 4 and plan.todo == []
    csv_path = os.path.join(out, "results.csv")
    with open(csv_path, encoding="utf-8") as fh:
        before = fh.read()
    # the command line says so and starts no cluster: nothing is left to run
    assert halfev_sweep.main([spec_path, "--out", out]) == 0
    text = capsys.readouterr().out
    assert "4 of 4 points already done" in text and "0 run" in text
    with open(csv_path, encoding="utf-8") as fh:
        assert fh.read() == before
    # the folder belongs to its spec: another one is refused before anything runs
    other = _write(os.path.join(os.path.dirname(spec_path), "other.yaml"),
                   dict(SMALLEST, grid={"speed_pi.kp": [50]}))
    assert halfev_sweep.main([other, "--out", out]) == 2
    assert "holds the results of another spec" in capsys.readouterr().err


@pytest.mark.graph
def test_diverging_point_is_a_failed_row_with_its_reason(tmp_path):
    # the cascade's clamps keep every gain bounded; an inductance far too small for the
    # 25 us integration step makes the plant itself diverge within milliseconds
    spec = parse_spec({"base": {"scenario": "short_test", "duration": 0.05},
                       "grid": {"plant.phase_inductance": [1e-7, 3e-4]}}, "diverging")
    out = str(tmp_path / "out")
    with dask_client(workers=2) as client:
        client.wait_for_workers(2)
        assert len(client.scheduler_info()["workers"]) == 2
        outcome = execute(prepare(spec, out), client)
    rows = {r["plant.phase_inductance"]: r for r in outcome.rows}
    assert (outcome.ran, outcome.failed, len(rows)) == (2, 1, 2)
    bad, good = rows[1e-7], rows[3e-4]
    assert bad["status"] == "diverged" and "diverged" in bad["error"]
    assert "divergence_current" in bad["error"] and math.isnan(bad["peak_slip"])
    assert good["status"] == "ok" and good["error"] == "" and good["peak_slip"] > 0
    assert sorted(read_results(out)["status"]) == ["diverged", "ok"]
    # a resumed run skips the failed point too, unless asked to retry it
    assert prepare(spec, out).todo == []
    assert [p.values for p in prepare(spec, out, retry_failed=True).todo] == [
        {"plant.phase_inductance": 1e-7}]


@pytest.mark.parametrize("per_task", [1, 2], ids=["alone", "sharing_a_task"])
def test_a_point_that_kills_its_worker_is_a_failed_row(tmp_path, monkeypatch, per_task):
    """A worker process that dies under a point (a segfault in a compiled library, the
    kernel's OOM killer) gives that point a failed row naming the loss; the other points'
    rows are kept and the sweep ends. A point that only shared the task (or the worker)
    with the killer runs again alone and keeps its row."""
    import dask
    import distributed  # noqa: F401 - its config defaults loaded before the set() below

    from halfev_ros.sim.sweep import executor as executor_mod
    real = executor_mod.run_points

    def dies_on_fast_gain(tasks, scenario):   # a local function: shipped to the worker by value
        if any(t.config["speed_pi"]["kp"] == 60.0 for t in tasks):
            os._exit(7)
        return real(tasks, scenario)

    monkeypatch.setattr(executor_mod, "run_points", dies_on_fast_gain)
    monkeypatch.setattr(executor_mod, "chunk_size", lambda plan, n_workers: per_task)
    spec = parse_spec({"base": {"scenario": "short_test", "duration": 0.05},
                       "grid": {"speed_pi.kp": [40.0, 60.0]}}, "dying")
    out = str(tmp_path / "out")
    with dask.config.set({"distributed.scheduler.allowed-failures": 0}), \
            dask_client(workers=1) as client:
        outcome = execute(prepare(spec, out), client)
    rows = {r["speed_pi.kp"]: r for r in outcome.rows}
    assert (outcome.ran, outcome.failed) == (2, 1)
    assert rows[40.0]["status"] == "ok"
    assert rows[60.0]["status"] == "failed" and "KilledWorker" in rows[60.0]["error"]
    assert math.isnan(rows[60.0]["peak_slip"])
    assert sorted(read_results(out)["status"]) == ["failed", "ok"]


def _faults_of_points(tasks, scenario):
    """Minor page faults of the last of two passes over ``tasks`` in this thread (a worker)."""
    import resource

    from halfev_ros.sim.sweep.point import run_point
    for _ in range(2):
        before = resource.getrusage(resource.RUSAGE_THREAD).ru_minflt
        for task in tasks:
            run_point(task, scenario)
    return os.environ.get("MALLOC_TRIM_THRESHOLD_"), \
        resource.getrusage(resource.RUSAGE_THREAD).ru_minflt - before


@pytest.mark.graph
@pytest.mark.skipif(platform.libc_ver()[0] != "glibc", reason="glibc's malloc tunables")
def test_a_worker_runs_points_without_mapping_their_arrays_anew(tmp_path, monkeypatch):
    """Dask starts its workers with MALLOC_TRIM_THRESHOLD_=65536, which fixes glibc's mmap
    threshold: every larger numpy array of a point was mapped and its pages faulted in
    anew (about 490 faults a short_test point). The sweep's cluster drops the variable."""
    from halfev_ros.sim.sweep.point import PointTask
    monkeypatch.delenv("MALLOC_TRIM_THRESHOLD_", raising=False)
    spec = parse_spec({"base": {"scenario": "short_test"},
                       "grid": {"speed_pi.kp": [40.0, 50.0, 60.0]}}, "faults")
    plan = prepare(spec, str(tmp_path / "out"))
    tasks = [PointTask(p.hash, p.config, spec.duration, (), 0.5) for p in plan.points]
    with dask_client(workers=1) as client:
        trim, faults = client.submit(_faults_of_points, tasks, spec.scenario,
                                     pure=False).result()
    assert trim is None
    assert faults < 20 * len(tasks), f"{faults} page faults for {len(tasks)} warm points"


@pytest.mark.parametrize("data, words", [
    ({"base": {"scenario": "short_test"}, "grid": {"speed_pi.kpp": [1, 2]}},
     ["speed_pi.kpp", "unknown parameter"]),
    ({"base": {"scenario": "short_test"}, "grid": {"speed_pi.kp": [40, -1]}},
     ["point 1", "kp must be >= 0"]),
    ({"base": {"scenario": "short_test"},
      "random": {"n": 3, "axes": {"speed_pi.kp": [1, 2]}}}, ["seed is required"]),
    ({"base": {"scenario": "no_such_scenario"}, "grid": GRID}, ["base.scenario"]),
    ({"base": {"scenario": "short_test"}, "grid": GRID, "metrics": ["nothing*"]},
     ["'nothing*' matches no metric"]),
    ({"base": {"scenario": "short_test"}}, ["no axes"]),
    ({"base": {"scenario": "short_test"}, "grid": GRID, "gird": {}}, ["unknown key", "gird"]),
])
def test_bad_spec_is_exit_2_with_one_line_before_anything_runs(tmp_path, capsys, data, words):
    spec = _write(tmp_path / "bad.yaml", data)
    out = tmp_path / "out"
    assert halfev_sweep.main([spec, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("halfev-sweep: ") and "\n" not in err
    for w in words:
        assert w in err
    assert not out.exists()


def test_sampled_axes_are_reproducible_and_in_bounds():
    base = {"scenario": "short_test"}
    lhs = {"base": base, "latin_hypercube": {"seed": 7, "n": 20, "axes": {
        "speed_pi.kp": [20, 100], "current_pi.kp": {"low": 1e-3, "high": 1e-1, "scale": "log"}}}}
    a = build_points(parse_spec(lhs, "lhs"))
    b = build_points(parse_spec(lhs, "lhs"))
    assert [p.values for p in a] == [p.values for p in b] and len(a) == 20
    kp = np.array([p.values["speed_pi.kp"] for p in a])
    # Latin hypercube: exactly one sample in each of the n equal strata of every axis
    assert sorted(np.floor((kp - 20) / 80 * 20).astype(int)) == list(range(20))
    logc = np.log10([p.values["current_pi.kp"] for p in a])
    assert sorted(np.floor((logc + 3) / 2 * 20).astype(int)) == list(range(20))
    other = dict(lhs, latin_hypercube=dict(lhs["latin_hypercube"], seed=8))
    assert [p.values for p in build_points(parse_spec(other, "lhs"))] != [p.values for p in a]
    rnd = build_points(parse_spec({"base": base, "grid": {"speed_pi.ki": [300, 400]},
                                   "random": {"seed": 1, "n": 5,
                                              "axes": {"speed_pi.kp": [20, 100]}}}, "r"))
    assert len(rnd) == 10  # the grid crossed with the samples
    # every grid point sees the same samples
    assert [p.values["speed_pi.kp"] for p in rnd[:5]] == [p.values["speed_pi.kp"] for p in rnd[5:]]
    assert all(20 <= p.values["speed_pi.kp"] <= 100 for p in rnd)


@pytest.mark.parametrize("distribution", ["uniform", "normal"])
def test_monte_carlo_stays_within_its_tolerances(distribution):
    spec = parse_spec({"base": {"scenario": "short_test", "set": {"plant.mass": 500}},
                       "monte_carlo": {"seed": 3, "n": 200, "distribution": distribution,
                                       "tolerance_pct": {"plant.mass": 10,
                                                         "plant.emf_constant": 5}}}, "mc")
    pts = build_points(spec)
    mass = np.array([p.values["plant.mass"] for p in pts])
    ke = np.array([p.values["plant.emf_constant"] for p in pts])
    assert np.all(np.abs(mass / 500.0 - 1) <= 0.10) and np.all(np.abs(ke / 1.3 - 1) <= 0.05)
    assert np.std(mass) > 5.0          # really spread, around the base value
    assert abs(np.mean(mass) - 500.0) < 5.0
    assert len({p.hash for p in pts}) == 200


def test_grid_ranges_and_content_hash(monkeypatch):
    spec = parse_spec({"base": {"scenario": "short_test"},
                       "grid": {"speed_pi.kp": {"start": 10, "stop": 1000, "num": 3,
                                                "scale": "log"}}}, "g")
    pts = build_points(spec)
    assert [p.values["speed_pi.kp"] for p in pts] == pytest.approx([10, 100, 1000])
    again = build_points(spec)
    assert [p.hash for p in pts] == [p.hash for p in again]
    # YAML 1.1 reads 1e-7 (no dot) as a string: a numeric axis takes it as --set does
    text = parse_spec({"base": {"scenario": "short_test"},
                       "grid": {"plant.phase_inductance": ["1e-7", 3e-4]}}, "g")
    assert text.grid["plant.phase_inductance"] == [1e-7, 3e-4]
    monkeypatch.setattr(points_mod, "__version__", "0.0.0-other")
    assert build_points(spec)[0].hash != pts[0].hash  # the package version is an input


def test_content_hash_follows_the_drive_cycle_file(tmp_path):
    """A scenario names its cycle by file: editing the CSV alone must give new hashes, so a
    resumed sweep reruns its points instead of keeping rows of the old cycle."""
    cycle = tmp_path / "shuttle.csv"
    scenario = tmp_path / "shuttle.yaml"
    scenario.write_text("scenario:\n  name: shuttle\n  vehicle: half_ev\n  road: dry\n"
                        f"  segments:\n    - {{name: run, cycle: {cycle}}}\n")
    data = {"base": {"scenario": str(scenario)}, "grid": {"speed_pi.kp": [40.0, 60.0]}}
    cycle.write_text("time_s,speed_mps\n0,0\n1,1.0\n2,2.0\n")
    before = [p.hash for p in build_points(parse_spec(data, "s"))]
    assert [p.hash for p in build_points(parse_spec(data, "s"))] == before
    cycle.write_text("time_s,speed_mps\n0,0\n1,1.0\n2,2.5\n")   # same text in the YAML
    after = [p.hash for p in build_points(parse_spec(data, "s"))]
    assert len(set(before)) == 2 and not set(before) & set(after)


def test_results_table_survives_a_partial_last_line(tmp_path):
    spec = parse_spec(SMALLEST, "t")
    pts = build_points(spec)
    metrics = metric_names(spec.scenario)[:2]
    table = ResultsTable(str(tmp_path), {"speed_pi.kp": float, "speed_pi.ki": float},
                         metrics).open()
    row = {"point": 0, "hash": pts[0].hash, "status": "ok", "error": "", "speed_pi.kp": 40.0,
           "speed_pi.ki": 300.0, metrics[0]: 0.1 + 0.2, metrics[1]: math.nan,
           "wall_time_s": 0.5, "bag": ""}
    table.add(row)
    table._fh.write("1,deadbeef,ok,,60.0")  # a crash in the middle of the next row
    table._fh.flush()
    table._fh.close()
    again = ResultsTable(str(tmp_path), {"speed_pi.kp": float, "speed_pi.ki": float},
                         metrics).open()
    assert list(again.by_hash) == [pts[0].hash]
    back = again.by_hash[pts[0].hash]
    assert back[metrics[0]] == 0.1 + 0.2 and math.isnan(back[metrics[1]])
    rows = again.close(pts)
    assert len(rows) == 1 and read_results(str(tmp_path))["point"] == [0]


def test_settling_time_and_pareto_front():
    t = np.arange(10) * 0.1
    err = np.array([2.0, 1.0, 0.6, 0.4, 0.2, 0.1, 0.0, 0.1, 0.0, 0.0])
    assert settling_time(t, err, 0.0, 1.0, 0.5) == pytest.approx(0.3)
    assert settling_time(t, np.zeros(10), 0.0, 1.0, 0.5) == 0.0
    assert math.isnan(settling_time(t, np.ones(10), 0.0, 1.0, 0.5))
    a = np.array([1.0, 2.0, 3.0, 2.5, np.nan])
    b = np.array([3.0, 1.0, 0.5, 2.0, 0.0])
    assert list(pareto_front(a, b)) == [0, 1, 2]


@pytest.mark.graph
def test_report_figures_best_points_and_verify_graph(grid_sweep, tmp_path, capfd):
    _, out = grid_sweep
    rep = tmp_path / "report"
    # capfd: the graph's executor needs real file descriptors behind sys.stderr
    rc = halfev_sweep.main(["report", out, "--out", str(rep), "--best", "2",
                            "--verify-graph", "1", "--verify-duration", "0.2"])
    text = capfd.readouterr().out
    assert rc == 0, text
    for name in ("metric_vs_speed_pi.kp.png", "metric_vs_speed_pi.ki.png", "heatmap.png",
                 "pareto.png", "report.md", "best.csv"):
        assert (rep / name).stat().st_size > 0, name
    table = read_results(out)
    errors = table["mean_abs_speed_error_kmh"]
    best = int(np.argmin(errors))
    assert f"1. point {table['point'][best]}:" in text
    assert f"speed_pi.kp={table['speed_pi.kp'][best]:g}" in text
    assert f"verify-graph: point {table['point'][best]}: OK" in text
    # a row whose inputs the spec does not yield is reported, exit 1
    from halfev_ros.tools.sweep.verify import verify_rows
    spec = load_spec(os.path.join(out, "spec.yaml"))
    assert verify_rows(spec, [{"point": 9, "hash": "0" * 64}]) == 1
    assert "hash unknown" in capfd.readouterr().out


def test_short_points_share_a_task_long_points_do_not():
    from halfev_ros.sim.sweep.executor import Plan, chunk_size

    def plan(n, duration):
        spec = parse_spec({"base": {"scenario": "short_test", "duration": duration},
                           "grid": {"speed_pi.kp": list(range(1, n + 1))}}, "c")
        pts = build_points(spec)
        return Plan(spec, "unused", pts, [], None, pts, 0)
    # 0.25 s of sim time = 2500 ticks: 24 points fill one task, but each worker keeps 4 tasks
    assert chunk_size(plan(100, 0.25), 1) == 24
    assert chunk_size(plan(100, 0.25), 2) == 12
    assert chunk_size(plan(100, 10.0), 2) == 1     # 100000 ticks: a task of its own
    assert chunk_size(plan(3, 0.25), 2) == 1


def test_progress_line():
    from halfev_ros.tools.sweep.run import Progress
    stream = io.StringIO()
    progress = Progress(stream)
    progress(4, 4, 1)
    line = stream.getvalue()
    assert line.startswith("\r") and "4/4 points" in line and "points/s" in line
    assert "ETA 0 s" in line and "1 failed" in line and line.endswith("\n")


@pytest.mark.graph
def test_bench_function_reports_its_figures():
    from halfev_ros.sim.sweep.bench import throughput
    fig = throughput(points=2, workers=(1, 2), duration=0.05, repeat=1)
    assert set(fig["workers"]) == {1, 2}
    for w in fig["workers"].values():
        assert w["failed"] == 0 and w["points_per_s"] > 0 and w["point_time_s"] > 0
    assert fig["bare_point_s"] > 0 and "overhead_pct" in fig and "speedup_2_vs_1" in fig
