# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Tests of halfev-report (halfev_ros.tools.report) on the shipped sample log and small bags.

Summary figures are checked against computations written here from the raw
arrays and the scenario file, not through the report's own helpers.
"""

import io
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

ROOT = Path(__file__).resolve().parents[2]
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

from halfev_ros import contract  # noqa: E402
from halfev_ros.io import bag, cdr  # noqa: E402
from halfev_ros.tools.report import cli, common, draw, source  # noqa: E402

SAMPLE = ROOT / "bags" / "paper_2022_sample"
PNG = b"\x89PNG\r\n\x1a\n"
FIGURES = ("speed", "slip", "torque", "currents", "emf", "duty", "energy", "overview",
           "loads", "dc_bus", "operating_points")


def _run(capsys, *argv):
    code = cli.main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def full_report(tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    code = cli.main([str(SAMPLE), "--out", str(out),
                     "--csv", "phase_currents,duty,wheel_state,dc_bus"])
    assert code == 0
    return out


@pytest.fixture(scope="module")
def arrays():
    """plant_state columns, speed_ref and phase currents of the sample, read from the bag."""
    ps = bag.read_arrays(SAMPLE, "/plant_state")
    ref = bag.read_arrays(SAMPLE, "/speed_ref")
    assert np.array_equal(ps.time_ns, ref.time_ns)
    cols = {label: ps.data[:, i] for i, label in enumerate(ps.labels)}
    cols["t"] = ps.time_ns / 1e9
    cols["ref"] = ref.data
    cols["phase_currents"] = bag.read_arrays(SAMPLE, "/phase_currents").data
    return cols


def test_sample_bag_is_small_and_complete():
    size = sum(f.stat().st_size for f in SAMPLE.iterdir())
    assert size < 5 * 2**20
    data = bag.info(SAMPLE)
    counts = {t["name"]: t["count"] for t in data["topics"]}
    assert set(counts) == {"/clock"} | {f"/{t.name}" for t in contract.TOPICS
                                        if t.name != "/clock"}
    assert data["duration_ns"] == 71_990_000_000
    # every 10th speed-loop tick, plus every tick inside the two 0.5 s windows (ends
    # included: 501 ticks each, 51 of them already multiples of 10)
    assert counts["/plant_state"] == 7200 + 2 * (501 - 51)
    assert counts["/phase_currents"] == 2 * 5001


def test_figures_exist_and_are_png(full_report):
    for name in FIGURES:
        path = full_report / f"{name}.png"
        data = path.read_bytes()
        assert data.startswith(PNG), path
        assert len(data) > 10_000, f"{path} looks empty ({len(data)} bytes)"


def _trapezoid(y, t):
    return float(np.trapezoid(y, t))


def test_summary_matches_independent_computation(full_report, arrays):
    s = json.loads((full_report / "summary.json").read_text())
    a = arrays
    t, v, ref = a["t"], a["vehicle_speed"], a["ref"]
    r = 0.28  # wheel_radius of config/half_ev.yaml, stored in the bag's params
    assert s["wheel_radius_m"] == r
    assert s["scenario"] == "paper_2022" and s["source"] == "halfev-sim"
    # config/scenarios/paper_2022.yaml: six 12 s segments, ramps of 8 s up/down, then a hold
    kinds = ["up", "down", "up", "down", "up", "hold"]
    assert [g["name"] for g in s["segments"]] == [
        "accelerate dry", "decelerate dry", "accelerate wet", "decelerate wet",
        "accelerate wet 2", "slope wet"]
    for i, (g, kind) in enumerate(zip(s["segments"], kinds, strict=False)):
        m = (t >= 12.0 * i) & (t < 12.0 * (i + 1))
        err = np.abs(v[m] - ref[m]) * 3.6
        assert g["mean_abs_speed_error_kmh"] == pytest.approx(err.mean(), rel=1e-12)
        assert g["max_abs_speed_error_kmh"] == pytest.approx(err.max(), rel=1e-12)
        settle_from = 12.0 * i + (8.0 if kind != "hold" else 0.0) + 1.0
        ms = m & (t >= settle_from)
        err_w = np.abs(a["wheel_speed"][ms] * r - ref[ms]) * 3.6
        assert g["settled_max_wheel_speed_error_kmh"] == pytest.approx(err_w.max(), rel=1e-12)
        if kind == "up":
            assert g["overshoot_kmh"] == pytest.approx(max(0.0, (v[m].max() - 80 / 3.6) * 3.6),
                                                       abs=1e-12)
        elif kind == "down":
            assert g["overshoot_kmh"] == pytest.approx(max(0.0, (60 / 3.6 - v[m].min()) * 3.6),
                                                       abs=1e-12)
        else:
            assert g["overshoot_kmh"] is None
        assert g["peak_slip"] == np.abs(a["slip"][m]).max()
    # energies: each row's period means over the time since the row before (the sample bag
    # keeps every 10th tick outside its windows), segment of a row: the one its period ends in
    p = a["dc_power"]
    span = np.diff(t, prepend=t[0])
    e_dc = p * span
    w = a["wheel_speed"]
    e_mech = a["motor_torque_mean"] * 0.5 * (w + np.roll(w, 1)) * span
    e_mech[0] = 0.0
    sums = {"trac": [0.0, 0.0], "regen": [0.0, 0.0]}
    for i, g in enumerate(s["segments"]):
        m = (t > 12.0 * i + 1e-9) & (t <= 12.0 * (i + 1) + 1e-9)
        dc, mech = e_dc[m].sum(), e_mech[m].sum()
        assert g["energy_net_Wh"] == pytest.approx(dc / 3600, rel=1e-12)
        if dc > 0 and mech > 0:
            assert g["traction_efficiency"] == pytest.approx(mech / dc, rel=1e-12)
            assert g["regeneration_efficiency"] is None
            sums["trac"][0] += mech
            sums["trac"][1] += dc
        elif dc < 0 and mech < 0:
            assert g["regeneration_efficiency"] == pytest.approx(dc / mech, rel=1e-12)
            sums["regen"][0] += dc
            sums["regen"][1] += mech
    assert s["energy_net_Wh"] == pytest.approx(e_dc.sum() / 3600, rel=1e-12)
    assert s["energy_drawn_Wh"] == pytest.approx(np.clip(e_dc, 0, None).sum() / 3600,
                                                 rel=1e-12)
    assert s["energy_regenerated_Wh"] == pytest.approx(np.clip(-e_dc, 0, None).sum() / 3600,
                                                       rel=1e-12)
    assert s["energy_drawn_Wh"] - s["energy_regenerated_Wh"] == pytest.approx(
        s["energy_net_Wh"], rel=1e-9)
    dist = a["position"][-1] - a["position"][0]
    assert s["distance_m"] == pytest.approx(dist, rel=1e-12)
    assert s["distance_source"] == "odom"
    assert s["Wh_per_km"] == pytest.approx(s["energy_net_Wh"] / (dist / 1000), rel=1e-12)
    assert s["traction_efficiency"] == pytest.approx(sums["trac"][0] / sums["trac"][1],
                                                     rel=1e-12)
    assert s["regeneration_efficiency"] == pytest.approx(sums["regen"][0] / sums["regen"][1],
                                                         rel=1e-12)
    assert s["regeneration_efficiency"] < 1.0
    assert 0.5 < s["traction_efficiency"] < 1.0
    assert s["peak_slip"] == np.abs(a["slip"]).max()
    assert s["peak_pair_current_A"] == np.abs(a["pair_current"]).max()
    assert s["peak_dc_current_A"] == np.abs(a["dc_current"]).max()
    assert s["peak_motor_torque_Nm"] == np.abs(a["motor_torque"]).max()
    assert s["peak_phase_current_A"] == np.abs(a["phase_currents"]).max()
    assert s["current_loop_samples"] == 10002
    assert s["current_loop_coverage_s"] == pytest.approx(1.0, abs=1e-3)


def test_summary_is_printed(capsys, tmp_path):
    code, out, _ = _run(capsys, SAMPLE, "--out", tmp_path, "--no-figures")
    assert code == 0
    assert "accelerate dry" in out and "Wh/km" in out and "traction" in out
    code, out, _ = _run(capsys, SAMPLE, "--out", tmp_path, "--no-figures", "--json")
    assert code == 0 and json.loads(out) == json.loads((tmp_path / "summary.json").read_text())


def test_csv_export_values(full_report):
    pc = bag.read_arrays(SAMPLE, "/phase_currents")
    lines = (full_report / "phase_currents.csv").read_text().splitlines()
    assert lines[0] == ("time,/phase_currents[0],/phase_currents[1],"
                        "/phase_currents[2]")
    table = np.array([[float(x) for x in line.split(",")] for line in lines[1:]])
    np.testing.assert_array_equal(table[:, 1:], pc.data)
    np.testing.assert_allclose(table[:, 0], pc.time_ns / 1e9, rtol=0, atol=1e-12)
    duty = np.loadtxt(full_report / "duty.csv", delimiter=",", skiprows=1)
    np.testing.assert_array_equal(duty[:, 1], bag.read_arrays(SAMPLE, "/duty").data)
    header = (full_report / "wheel_state.csv").read_text().splitlines()[0]
    assert header == ("time,/wheel_state.position.front_wheel,"
                      "/wheel_state.velocity.front_wheel,/wheel_state.effort.front_wheel")
    ws = np.loadtxt(full_report / "wheel_state.csv", delimiter=",", skiprows=1)
    ps = bag.read_arrays(SAMPLE, "/plant_state")
    cols = {label: ps.data[:, i] for i, label in enumerate(ps.labels)}
    np.testing.assert_array_equal(ws[:, 2], cols["wheel_speed"])
    np.testing.assert_array_equal(ws[:, 3], cols["motor_torque"])
    dc = np.loadtxt(full_report / "dc_bus.csv", delimiter=",", skiprows=1)
    assert np.all(dc[:, 1] == 300.0)
    # BatteryState counts the drawn current negative; the status follows the sign
    np.testing.assert_array_equal(dc[:, 2], (-cols["dc_current"]).astype(np.float32))
    np.testing.assert_array_equal(dc[:, 3], np.where(dc[:, 2] < 0, 2, np.where(dc[:, 2] > 0, 1,
                                                                              3)))
    assert {1, 2} <= set(dc[:, 3].tolist())   # the sample brakes and drives


def test_window_zooms_figures_and_csv(capsys, tmp_path, full_report):
    code, out, err = _run(capsys, SAMPLE, "--out", tmp_path, "--window", "0:0.05",
                          "--csv", "phase_currents")
    assert code == 0, err
    for name in FIGURES:
        data = (tmp_path / f"{name}.png").read_bytes()
        assert data.startswith(PNG) and len(data) > 10_000
        assert data != (full_report / f"{name}.png").read_bytes()
    table = np.loadtxt(tmp_path / "phase_currents.csv", delimiter=",", skiprows=1)
    assert table.shape == (501, 4)
    assert table[0, 0] == 0.0 and table[-1, 0] == pytest.approx(0.05, abs=1e-12)
    pc = bag.read_arrays(SAMPLE, "/phase_currents")
    np.testing.assert_array_equal(table[:, 1:], pc.data[:501])
    # the summary covers the whole log whatever the window
    assert json.loads((tmp_path / "summary.json").read_text())["end_s"] == pytest.approx(71.99)


def test_drawable_window_gaps_and_envelope():
    t = np.arange(200_000) * 1e-4
    y = np.sin(2 * np.pi * 150 * t) * (1 + t)
    y[123_457] = 50.0  # one spike must survive the envelope
    tt, yy = draw.drawable(t, y, (1.0, 1.01))
    assert tt.min() >= 1.0 - 1e-4 - 1e-12 and tt.max() <= 1.01 + 1e-4 + 1e-12
    assert tt.size == 103 and np.array_equal(yy, y[9999:10102])
    tt, yy = draw.drawable(t, y)
    assert tt.size <= draw.MAX_POINTS + 2
    assert np.nanmax(yy) == 50.0 and np.nanmin(yy) == y.min()
    # two sample windows far apart: one NaN between them, no line across the gap
    t2 = np.r_[np.arange(100) * 1e-4, 5.0 + np.arange(100) * 1e-4]
    tt, yy = draw.drawable(t2, np.ones_like(t2))
    assert np.isnan(yy).sum() == 1 and tt.size == 201


def _truncated_copy(tmp_path):
    dst = tmp_path / "cut"
    dst.mkdir()
    shutil.copy(SAMPLE / "metadata.yaml", dst / "metadata.yaml")
    src = SAMPLE / "paper_2022_sample_0.mcap"
    with open(src, "rb") as f:
        (dst / src.name).write_bytes(f.read(1_000_000))
    return dst


def test_bad_inputs(capsys, tmp_path):
    (tmp_path / "empty").mkdir()
    (tmp_path / "junk.mcap").write_bytes(b"not an mcap file at all")
    cut = _truncated_copy(tmp_path)
    cases = [
        (tmp_path / "missing", "no such file or directory"),
        (tmp_path / "empty", "has no .mcap file"),
        (tmp_path / "junk.mcap", "is not an MCAP file"),
        (cut, f"halfev-bag recover {cut}"),
    ]
    for path, text in cases:
        code, out, err = _run(capsys, path, "--out", tmp_path / "out")
        assert code == 2, path
        assert text in err and err.count("\n") == 1, err
    for argv, text in ((("--window", "1:0"), "T0 < T1"), (("--window", "x"), "T0:T1"),
                       (("--csv", "nope"), "'nope' is not in the bag"),
                       (("--csv", "/plant_state", "--no-figures"), None)):
        code, out, err = _run(capsys, SAMPLE, "--out", tmp_path / "out2", *argv)
        if text is None:
            assert code == 0 and (tmp_path / "out2" / "plant_state.csv").is_file()
        else:
            assert code == 2 and text in err, err


def test_corrupt_chunk_is_a_clear_error(capsys, tmp_path):
    dst = tmp_path / "bad"
    shutil.copytree(SAMPLE, dst)
    mcap = dst / "paper_2022_sample_0.mcap"
    data = bytearray(mcap.read_bytes())
    middle = len(data) // 3
    data[middle:middle + 4096] = b"\xff" * 4096
    mcap.write_bytes(bytes(data))
    code, out, err = _run(capsys, dst, "--out", tmp_path / "out", "--no-figures")
    assert code == 2 and err.startswith("halfev-report: ") and err.count("\n") == 1, err


@pytest.mark.graph
def test_command_line_has_no_traceback(tmp_path):
    cut = _truncated_copy(tmp_path)
    env = dict(os.environ)
    r = subprocess.run([sys.executable, "-m", "halfev_ros.tools.report", str(cut), "--out",
                        str(tmp_path / "o")], capture_output=True, text=True, env=env, timeout=120)
    assert r.returncode == 2
    assert "Traceback" not in r.stderr and "halfev-bag recover" in r.stderr


def test_minimal_bag_without_scenario(capsys, tmp_path):
    """A bag with plant_state only, in the root namespace, and no stored scenario or params."""
    labels = contract.PLANT_STATE_LABELS
    n = 1001
    t_ns = np.arange(n, dtype=np.int64) * 1_000_000
    state = np.zeros((n, len(labels)))
    col = {name: i for i, name in enumerate(labels)}
    state[:, col["dc_power"]] = 1000.0                  # 1 kW for 1 s
    state[:, col["position"]] = np.linspace(0.0, 10.0, n)
    state[:, col["vehicle_speed"]] = 10.0
    state[:, col["slip"]] = np.linspace(-0.01, 0.02, n)
    with bag.BagWriter(tmp_path / "min") as w:
        w.add_topic("/plant_state", "std_msgs/msg/Float64MultiArray")
        w.write_batch("/plant_state", t_ns,
                      cdr.float64_multiarray(state, cdr.MultiArrayLayout.labelled(labels)))
    code, out, err = _run(capsys, tmp_path / "min", "--out", tmp_path / "o", "--json")
    assert code == 0, err
    assert "wheel_radius" in err  # warned: default radius used
    s = json.loads(out)
    assert [g["name"] for g in s["segments"]] == ["whole log"]
    assert s["energy_net_Wh"] == pytest.approx(1000 / 3600, rel=1e-12)
    assert s["energy_regenerated_Wh"] == 0.0
    assert s["Wh_per_km"] == pytest.approx((1000 / 3600) / 0.01, rel=1e-12)
    assert s["peak_slip"] == pytest.approx(0.02)
    assert s["traction_efficiency"] is None and s["peak_phase_current_A"] is None
    assert all((tmp_path / "o" / f"{name}.png").is_file() for name in FIGURES)


def test_offline_run_energy_agrees_with_simulation(capsys, tmp_path):
    """The report's trapezoid energy of a 1 kHz log is close to the plant's own integral."""
    from halfev_ros.config.params import load_config
    from halfev_ros.config.scenario import Scenario
    from halfev_ros.sim import bag as offline_bag
    from halfev_ros.sim import runner as sim
    scenario = Scenario.load("short_test")
    res = sim.run(load_config(scenario.vehicle), scenario, duration=0.2)
    offline_bag.write_bag(res, tmp_path / "b", namespace="/car")
    code, out, err = _run(capsys, tmp_path / "b", "--out", tmp_path / "o", "--no-figures",
                          "--json")
    assert code == 0, err
    s = json.loads(out)
    assert s["energy_net_Wh"] == pytest.approx(res.energy["dc"] / 3600, rel=1e-2)
    assert s["peak_phase_current_A"] == np.abs(res.currents).max()
    assert s["current_loop_samples"] == 2000
    assert [g["name"] for g in s["segments"]] == ["hold"]  # 0.2 s run: only the first segment


def test_odometry_in_summary_and_csv(capsys, tmp_path):
    """The summary's distance comes from odom; it agrees with the trapezoidal integral of
    vehicle_speed (1 kHz trapezoids against the plant's RK4 position: within 1e-6 m), and
    the CSV export tabulates odom and dc_bus in the message's sign convention."""
    from halfev_ros.config.params import load_config
    from halfev_ros.config.scenario import Scenario
    from halfev_ros.sim import bag as offline_bag
    from halfev_ros.sim import runner as sim
    scenario = Scenario.load("short_test")
    res = sim.run(load_config(scenario.vehicle), scenario, duration=0.3, record_current=False)
    offline_bag.write_bag(res, tmp_path / "b", namespace="/car")
    code, out, err = _run(capsys, tmp_path / "b", "--out", tmp_path / "o", "--no-figures",
                          "--json", "--csv", "odom,dc_bus")
    assert code == 0, err
    s = json.loads(out)
    v = bag.read_arrays(tmp_path / "b", "/car/vehicle_speed")
    assert s["distance_source"] == "odom"
    assert s["distance_m"] == pytest.approx(_trapezoid(v.data, v.time_ns / 1e9), abs=1e-6)
    assert s["distance_m"] == res.column("position")[-1] - res.column("position")[0]
    lines = (tmp_path / "o" / "odom.csv").read_text().splitlines()
    assert lines[0].split(",")[:3] == ["time", "/car/odom.position.x", "/car/odom.position.y"]
    odom = np.loadtxt(tmp_path / "o" / "odom.csv", delimiter=",", skiprows=1)
    np.testing.assert_array_equal(odom[:, 1], res.column("position"))
    np.testing.assert_array_equal(odom[:, 7], 1.0)   # orientation.w
    np.testing.assert_array_equal(odom[:, 8], res.column("vehicle_speed"))
    dc = np.loadtxt(tmp_path / "o" / "dc_bus.csv", delimiter=",", skiprows=1)
    np.testing.assert_array_equal(dc[:, 2], (-res.column("dc_current")).astype(np.float32))


def test_topic_lookup():
    topics = source.Topics({"/a/plant_state": "x", "/b/plant_state": "x", "/clock": "c",
                            "/a/duty": "d"})
    assert topics.find("duty") == "/a/duty"
    assert topics.find("/clock") == "/clock" and topics.find("clock") == "/clock"
    assert topics.find("gates") is None
    with pytest.raises(common.ReportError, match="several namespaces"):
        topics.find("plant_state")
    assert source.Topics(topics.types, "/b/").find("plant_state") == "/b/plant_state"
    with pytest.raises(common.ReportError, match="no 'hall' topic"):
        topics.find("hall", required=True)


def test_progress_bar_on_a_terminal():
    stream = io.StringIO()
    bar = common.Progress(2, stream=stream, enabled=True)
    bar.step("one")
    bar.step("two")
    bar.close()
    assert " 50% one" in stream.getvalue() and "100% two" in stream.getvalue()
    quiet = io.StringIO()
    common.Progress(2, stream=quiet, enabled=False).step("x")
    assert quiet.getvalue() == ""


def test_stored_params_shape():
    params = yaml.safe_load(bag.custom_data(SAMPLE)["halfev.params_yaml"])
    assert params["plant"]["ros__parameters"]["wheel_radius"] == 0.28
