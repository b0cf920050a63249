# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""halfev-report on the three_wheeler and motor_bench layouts (paper 2's vehicle and drive).

Small offline bags of both layouts are simulated here (a few seconds of sim
time, the bench with the averaged inverter to keep the tests fast). Summary
figures are checked against computations written here from the raw bag
arrays and the scenario given here, and against the physics the figures must
show (normal loads summing to m g cos(slope), a steady bench torque equal to
the load torque plus B*w).
"""

import json
import math
import os
from pathlib import Path

import numpy as np
import pytest

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

from halfev_ros.config.params import load_config  # noqa: E402
from halfev_ros.config.scenario import Scenario  # noqa: E402
from halfev_ros.io import bag  # noqa: E402
from halfev_ros.sim import bag as offline_bag  # noqa: E402
from halfev_ros.sim import runner as sim
from halfev_ros.sim.summary import summary  # noqa: E402
from halfev_ros.tools.report import cli, common, figures, motor_bench, three_wheeler  # noqa: E402
from halfev_ros.tools.report.log import open_log  # noqa: E402
from halfev_ros.tools.report.summary import summarize  # noqa: E402

PNG = b"\x89PNG\r\n\x1a\n"
WHEELS = ("front", "rear_left", "rear_right")
COMMON = ("speed", "torque", "currents", "emf", "duty", "energy", "paper2", "overview",
          "operating_points")
FIGURES_3W = COMMON + ("slip", "tire_forces", "normal_loads", "velocity", "wheel_rpm",
                       "dc_bus")
FIGURES_BENCH = COMMON

# three_wheeler: a gentle start, a 4 degree slope, level road again (starts 0, 2.5, 4 s)
SCENARIO_3W = {"scenario": {
    "name": "tw_report_test", "vehicle": "three_wheeler", "initial": {"speed_kmh": 0.0},
    "segments": [
        {"name": "accelerate", "duration": 2.5, "ramp_kmh": [0.0, 6.0], "ramp_time": 1.5},
        {"name": "slope", "duration": 1.5, "hold_kmh": 6.0, "slope_deg": 4.0},
        {"name": "level", "duration": 1.0, "hold_kmh": 6.0}]}}
EDGES_3W = (0.0, 2.5, 4.0, 5.0)

# motor bench: speed step 0 -> 60 rad/s at 1 N m, load step to 3 N m at 1.5 s
SCENARIO_BENCH = {"scenario": {
    "name": "bench_report_test", "vehicle": "bldc_drive_paper2", "initial": {"speed": 0.0},
    "segments": [
        {"name": "speed step", "duration": 1.5, "hold": 60.0, "load_torque": 1.0},
        {"name": "load step", "duration": 1.5, "hold": 60.0, "load_torque": 3.0}]}}
B_BENCH = 0.005      # N m s/rad, viscous_friction of config/bldc_drive_paper2.yaml


def _write(tmp_path_factory, name, config, scenario):
    res = sim.run(config, Scenario(scenario, source=f"<{name} test scenario>"))
    path = tmp_path_factory.mktemp(name) / "bag"
    offline_bag.write_bag(res, path)
    return path


@pytest.fixture(scope="module")
def bag_3w(tmp_path_factory):
    return _write(tmp_path_factory, "tw", load_config("three_wheeler"), SCENARIO_3W)


@pytest.fixture(scope="module")
def bag_bench(tmp_path_factory):
    config = load_config("bldc_drive_paper2", {"plant": {"inverter_mode": "averaged"}})
    return _write(tmp_path_factory, "bench", config, SCENARIO_BENCH)


def _report(bag_path, out, *options):
    code = cli.main([str(bag_path), "--out", str(out), *options])
    assert code == 0
    return json.loads((Path(out) / "summary.json").read_text())


@pytest.fixture(scope="module")
def report_3w(bag_3w, tmp_path_factory):
    out = tmp_path_factory.mktemp("report_tw")
    return out, _report(bag_3w, out)


@pytest.fixture(scope="module")
def report_bench(bag_bench, tmp_path_factory):
    out = tmp_path_factory.mktemp("report_bench")
    return out, _report(bag_bench, out)


def _columns(bag_path):
    """plant_state columns at the speed_ref ticks; ``dc_energy_J`` the DC energy of every
    row (the end of the run's too: its period mean times the time since the row before)."""
    ps = bag.read_arrays(bag_path, "/plant_state")
    ref = bag.read_arrays(bag_path, "/speed_ref")
    n = len(ref.time_ns)
    assert len(ps.time_ns) == n + 1   # the plant's last row is the end of the run
    assert np.array_equal(ps.time_ns[:n], ref.time_ns)
    cols = {label: ps.data[:n, i] for i, label in enumerate(ps.labels)}
    cols["t"] = ps.time_ns[:n] / 1e9
    cols["ref"] = ref.data
    p_all = ps.data[:, list(ps.labels).index("dc_power")]
    cols["dc_energy_J"] = float(np.sum(p_all[1:] * np.diff(ps.time_ns / 1e9)))
    return cols


def _check_pngs(out, names):
    files = sorted(p.stem for p in Path(out).glob("*.png"))
    assert files == sorted(names)
    for name in names:
        data = (Path(out) / f"{name}.png").read_bytes()
        assert data.startswith(PNG), name
        assert len(data) > 10_000, f"{name}.png looks empty ({len(data)} bytes)"


# ---------------------------------------------------------------- three_wheeler

def test_three_wheeler_figures(report_3w):
    out, summary = report_3w
    assert summary["layout"] == "three_wheeler"
    _check_pngs(out, FIGURES_3W)


def test_three_wheeler_summary_matches_arrays(report_3w, bag_3w):
    _, s = report_3w
    a = _columns(bag_3w)
    t = a["t"]
    assert [g["name"] for g in s["segments"]] == ["accelerate", "slope", "level"]
    for g, start, end in zip(s["segments"], EDGES_3W[:-1], EDGES_3W[1:], strict=False):
        m = (t >= start) & (t < end)
        err = np.abs(a["vehicle_speed"][m] - a["ref"][m]) * 3.6
        assert g["mean_abs_speed_error_kmh"] == pytest.approx(err.mean(), rel=1e-12)
        for w in WHEELS:
            fz = a["normal_load_front" if w == "front" else f"normal_load_{w}"][m]
            fx = a[f"tire_force_{w}"][m]
            got = g["wheels"][w]
            assert got["mean_normal_load_N"] == pytest.approx(fz.mean(), rel=1e-12)
            assert got["min_normal_load_N"] == fz.min()
            assert got["mean_tire_force_N"] == pytest.approx(fx.mean(), rel=1e-12, abs=1e-12)
            assert got["peak_abs_tire_force_N"] == np.abs(fx).max()
            assert got["peak_abs_slip"] == np.abs(a[f"slip_{w}"][m]).max()
            assert got["max_wheel_rpm"] == a[f"wheel_rpm_{w}"][m].max()
    for w in WHEELS:
        assert s["peak_wheel_rpm"][w] == np.abs(a[f"wheel_rpm_{w}"]).max()
    assert s["peak_motor_speed_rpm"] == pytest.approx(
        np.abs(a["motor_speed"]).max() * 60 / (2 * np.pi), rel=1e-12)
    # the common vehicle figures are still there
    assert s["energy_net_Wh"] == pytest.approx(a["dc_energy_J"] / 3600, rel=1e-12)


def test_three_wheeler_loads_are_the_normal_loads(report_3w, bag_3w):
    """The loads the report draws and sums up carry the car: Fzf + Fzrl + Fzrr = m g cos(slope)
    (no lift in config/three_wheeler.yaml), and the slope unloads the front wheel."""
    _, s = report_3w
    a = _columns(bag_3w)
    total = a["normal_load_front"] + a["normal_load_rear_left"] + a["normal_load_rear_right"]
    np.testing.assert_allclose(total, 300.0 * 9.81 * np.cos(a["slope"]), rtol=1e-9)
    assert np.degrees(a["slope"]).max() == pytest.approx(4.0)
    by = {g["name"]: g["wheels"] for g in s["segments"]}
    assert by["slope"]["front"]["mean_normal_load_N"] < by["level"]["front"]["mean_normal_load_N"]
    # climbing needs more rear drive force than the level road at the same speed
    rear = {name: wheels["rear_left"]["mean_tire_force_N"] for name, wheels in by.items()}
    assert rear["slope"] > rear["level"]


def test_three_wheeler_shading_marks_the_slope(bag_3w):
    from matplotlib.figure import Figure
    log = open_log(bag_3w)
    assert log.layout == "three_wheeler"
    ax = Figure().subplots()
    three_wheeler.PANELS_3W["tire_forces"][0](ax, log, None)
    spans = [p.get_x() for p in ax.patches], [p.get_width() for p in ax.patches]
    assert spans == ([2.5], [pytest.approx(1.5)])       # the slope segment only
    top = [c for c in ax.child_axes if c.get_xticks().size]
    names = [x.get_text() for x in top[0].get_xticklabels()]
    assert names == ["accelerate\ndry, level", "slope\ndry, 4.0° uphill", "level\ndry, level"]
    np.testing.assert_allclose(top[0].get_xticks(), [1.25, 3.25, 4.5 - 0.0005], atol=1e-3)


def test_three_wheeler_window_and_layout_override(bag_3w, report_3w, tmp_path):
    full, _ = report_3w
    _report(bag_3w, tmp_path / "zoom", "--window", "2.4:2.6")
    _check_pngs(tmp_path / "zoom", FIGURES_3W)
    for name in FIGURES_3W:
        zoomed = (tmp_path / "zoom" / f"{name}.png").read_bytes()
        assert zoomed != (full / f"{name}.png").read_bytes(), name
    # forcing the half_ev layout gives the paper-1 summary and figure set, no per-wheel ones
    s = _report(bag_3w, tmp_path / "he", "--layout", "half_ev", "--no-figures")
    assert "layout" not in s and "wheels" not in s["segments"][0]
    assert open_log(bag_3w, layout="half_ev").layout == "half_ev"
    single, pages = figures.figure_plan("half_ev")
    assert [k for k, _ in single] == list(common.FIGURES) and [p[0] for p in pages] == ["overview"]


# ---------------------------------------------------------------- motor bench

def _settling_scan(t, w, target, band, start):
    """Walk back from the end to the last sample outside the band."""
    for k in range(len(w) - 1, -1, -1):
        if abs(w[k] - target) > band:
            return None if k == len(w) - 1 else t[k + 1] - start
    return 0.0


def test_bench_figures(report_bench, bag_bench, tmp_path):
    out, summary = report_bench
    assert summary["layout"] == "motor_bench"
    _check_pngs(out, FIGURES_BENCH)
    _report(bag_bench, tmp_path, "--window", "0:0.05")
    _check_pngs(tmp_path, FIGURES_BENCH)
    for name in FIGURES_BENCH:
        assert (tmp_path / f"{name}.png").read_bytes() != (out / f"{name}.png").read_bytes()


def test_bench_summary_matches_own_scan(report_bench, bag_bench):
    _, s = report_bench
    a = _columns(bag_bench)
    t, w, te = a["t"], a["wheel_speed"], a["motor_torque"]
    assert s["viscous_friction_Nms"] == B_BENCH and s["wheel_radius_m"] == 1.0
    segs = s["segments"]
    assert [g["name"] for g in segs] == ["speed step", "load step"]
    expected = ((0.0, 1.5, 1.0, 60.0), (1.5, 3.0, 3.0, 0.0))
    for g, (start, end, load, step) in zip(segs, expected, strict=True):
        m = (t >= start) & (t < end)
        ts, ws, tes = t[m], w[m], te[m]
        band = 0.02 * (step if step else 60.0)
        assert g["speed_step_rad_s"] == step and g["load_torque_Nm"] == load
        assert g["settling_band_rad_s"] == pytest.approx(band, rel=1e-12)
        assert g["settling_time_s"] == pytest.approx(_settling_scan(ts, ws, 60.0, band, start),
                                                     abs=1e-12)
        steady = ts >= ts[-1] - 0.5 - 1e-9      # both ends of the 0.5 s included
        assert g["steady_torque_Nm"] == pytest.approx(tes[steady].mean(), rel=1e-12)
        assert g["steady_speed_rad_s"] == pytest.approx(ws[steady].mean(), rel=1e-12)
        assert g["expected_torque_Nm"] == pytest.approx(load + B_BENCH * ws[steady].mean(),
                                                        rel=1e-12)
        # the bench equation at steady state: Te = T_load + B*w (J dw/dt ~ 0)
        assert g["steady_torque_Nm"] == pytest.approx(g["expected_torque_Nm"], rel=0.01)
        assert g["max_abs_speed_error_rad_s"] == pytest.approx(np.abs(ws - a["ref"][m]).max(),
                                                               rel=1e-12)
        assert g["peak_motor_torque_Nm"] == np.abs(tes).max()
    first, second = segs
    assert 0.1 < first["settling_time_s"] < 1.0         # the step settles inside the segment
    assert first["overshoot_rad_s"] == pytest.approx(max(0.0, w[t < 1.5].max() - 60.0), abs=1e-12)
    assert first["overshoot_pct"] == pytest.approx(100 * first["overshoot_rad_s"] / 60.0)
    assert second["overshoot_rad_s"] is None             # a load step, no speed step
    assert s["peak_speed_rpm"] == pytest.approx(np.abs(w).max() * 30 / np.pi, rel=1e-12)
    assert "peak_slip" not in s and "distance_m" not in s   # no vehicle on a bench


def test_bench_load_torque_from_the_scenario(bag_bench):
    log = open_log(bag_bench)
    assert log.layout == "motor_bench" and log.viscous_friction == B_BENCH
    load = log.load_torque()
    np.testing.assert_array_equal(load, np.where(log.t < 1.5, 1.0, 3.0))


def test_bench_table_and_json(capsys, bag_bench, tmp_path):
    assert cli.main([str(bag_bench), "--out", str(tmp_path), "--no-figures"]) == 0
    out = capsys.readouterr().out
    assert "layout motor_bench" in out and "speed step" in out and "settle" in out
    assert cli.main([str(bag_bench), "--out", str(tmp_path), "--no-figures", "--json"]) == 0
    assert json.loads(capsys.readouterr().out) == json.loads(
        (tmp_path / "summary.json").read_text())


def test_wrong_layout_is_a_clear_error(capsys, bag_bench, tmp_path):
    code = cli.main([str(bag_bench), "--out", str(tmp_path), "--layout", "three_wheeler"])
    err = capsys.readouterr().err
    assert code == 2 and "normal_load_rear_left" in err and err.count("\n") == 1, err


def test_settling_time_edges():
    t = np.arange(6) * 0.1
    assert motor_bench.settling_time(t, [0, 0, 0, 0, 0, 0], 0.0, 0.1, 0.0) == 0.0
    assert motor_bench.settling_time(t, [5, 3, 0.05, 2, 0, 0], 0.0, 0.1, 0.0) == pytest.approx(0.4)
    assert motor_bench.settling_time(t, [0, 0, 0, 0, 0, 1], 0.0, 0.1, 0.0) is None
    for w in ([5, 3, 0.05, 2, 0, 0], [1, 0, 0, 0, 0, 0]):
        assert motor_bench.settling_time(t, w, 0.0, 0.1, 0.0) == pytest.approx(
            _settling_scan(t, w, 0.0, 0.1, 0.0))
    assert math.isclose(motor_bench.running_mean(t, np.ones(6), 0.2)[3], 1.0)


# half_ev: a hold, a rising and a falling ramp, each settled for 0.2 s at its end
SCENARIO_HALF_EV = {"scenario": {
    "name": "he_summary_test", "vehicle": "half_ev", "initial": {"speed_kmh": 60.0},
    "segments": [
        {"name": "hold", "duration": 1.2, "hold_kmh": 60.0},
        {"name": "up", "duration": 1.5, "ramp_kmh": [60.0, 61.0], "ramp_time": 0.3},
        {"name": "down", "duration": 1.5, "ramp_kmh": [61.0, 60.0], "ramp_time": 0.3}]}}
TRACKING = ("mean_abs_speed_error_kmh", "max_abs_speed_error_kmh",
            "settled_max_wheel_speed_error_kmh", "peak_slip")


def test_report_and_offline_summary_agree_on_one_run(tmp_path):
    """halfev-report on a run's bag gives the tracking figures halfev-sim prints for it."""
    res = sim.run(load_config("half_ev"), Scenario(SCENARIO_HALF_EV, source="<he test>"),
                  record_current=False)
    offline_bag.write_bag(res, tmp_path / "bag")
    offline = summary(res)["segments"]
    reported = summarize(open_log(tmp_path / "bag"))["segments"]
    assert [g["name"] for g in reported] == [g["name"] for g in offline] == ["hold", "up", "down"]
    for a, b in zip(offline, reported, strict=False):
        assert a["start_s"] == b["start_s"] and a["road"] == b["road"]
        for key in TRACKING:
            assert math.isfinite(a[key]) and b[key] == pytest.approx(a[key], rel=1e-12, abs=1e-15)
    # past the ramps' final speed: the same; a hold has no overshoot (0.0 offline, null reported)
    assert offline[0]["overshoot_kmh"] == 0.0 and reported[0]["overshoot_kmh"] is None
    for a, b in zip(offline[1:], reported[1:], strict=False):
        assert b["overshoot_kmh"] == pytest.approx(a["overshoot_kmh"], rel=1e-12, abs=1e-15)
