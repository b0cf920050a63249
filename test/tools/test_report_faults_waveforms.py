# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""halfev-report: fault windows, the duty saturation share, the summarized AC waveforms and
the three-wheeler's rear-wheel lines.

Expected values come from the scenario file and the raw bag arrays, computed here.
"""

import json
import math
import struct
from pathlib import Path

import numpy as np
import pytest

from halfev_ros.config.params import load_config
from halfev_ros.config.scenario import Scenario
from halfev_ros.io import bag
from halfev_ros.sim import bag as offline_bag
from halfev_ros.sim import runner
from halfev_ros.sim.summary import Span, add_duty_saturation, saturation_share, summary
from halfev_ros.tools.report import cli, three_wheeler, waveforms
from halfev_ros.tools.report.log import open_log
from halfev_ros.tools.report.panels import panel_currents, panel_emf

ROOT = Path(__file__).resolve().parents[2]
DURATION_S = 1.0        # faults_demo: hall stuck, hall invalid, and the current offset begun


@pytest.fixture(scope="module")
def faults_run():
    sc = Scenario.load("faults_demo")
    return runner.run(load_config(sc.vehicle), sc, DURATION_S)


@pytest.fixture(scope="module")
def faults_bag(faults_run, tmp_path_factory):
    path = tmp_path_factory.mktemp("faults") / "bag"
    offline_bag.write_bag(faults_run, path)
    return path


def _figure():
    import matplotlib
    matplotlib.use("Agg")
    from matplotlib.figure import Figure
    return Figure(figsize=(8, 3)).subplots()


def test_saturation_share_per_span():
    t = np.arange(10) * 0.1
    u = np.array([1.0, 1.0, 0.5, -1.0, 0.2, 0.3, 0.3, 1.0 - 1e-12, 0.9, 0.0])
    spans = [Span("a", 0.0, 0.5, "hold", 0, 0, 0, "dry", 0), Span("b", 0.5, 1.0, "hold", 0, 0, 0,
                                                                "dry", 0)]
    segments = [{"name": "a", "start_s": 0.0}, {"name": "b", "start_s": 0.5}]
    whole = add_duty_saturation(segments, t, u, 1.0, spans)
    assert whole == pytest.approx(4 / 10)
    assert segments[0]["duty_saturation_share"] == pytest.approx(3 / 5)
    assert segments[1]["duty_saturation_share"] == pytest.approx(1 / 5)
    assert math.isnan(saturation_share([], 1.0))
    assert saturation_share([0.5, 0.5], 0.5) == 1.0


def test_offline_summary_reports_duty_saturation(faults_run):
    s = summary(faults_run)
    limit = faults_run.config["current_pi"]["duty_limit"]
    at_limit = np.abs(faults_run.duty) >= limit * (1 - 1e-9)
    assert s["duty_saturation_share"] == pytest.approx(float(np.mean(at_limit)))
    assert 0.0 < s["duty_saturation_share"] < 1.0   # the invalid Hall code drives u to a limit
    assert s["segments"][0]["duty_saturation_share"] == pytest.approx(float(np.mean(at_limit)))


def test_report_marks_the_scenario_fault_windows(faults_bag, tmp_path, capsys):
    code = cli.main([str(faults_bag), "--out", str(tmp_path), "--json"])
    out = capsys.readouterr().out
    assert code == 0
    s = json.loads(out)
    expected = [(e.name, e.kind, e.at, min(e.at + e.duration, DURATION_S))
                for e in Scenario.load("faults_demo").events
                if e.at is not None and e.at < DURATION_S]
    got = [(f["name"], f["kind"], f["start_s"], f["end_s"]) for f in s["faults"]]
    assert [g[:2] for g in got] == [e[:2] for e in expected]
    # windows start and end on speed-loop ticks (1 ms); the last one is cut by the log end
    for (_, _, t0, t1), (_, _, e0, e1) in zip(got, expected, strict=False):
        assert t0 == pytest.approx(e0, abs=1.1e-3) and t1 == pytest.approx(e1, abs=1.1e-3)
    duty = bag.read_arrays(faults_bag, "/duty").data.reshape(-1)
    assert s["duty_saturation_share"] == pytest.approx(float(np.mean(np.abs(duty) >= 1.0 - 1e-9)))
    assert (tmp_path / "speed.png").stat().st_size > 0


def _string_cdr(text):
    raw = text.encode() + b"\0"
    return b"\x00\x01\x00\x00" + struct.pack("<I", len(raw)) + raw


def test_fault_windows_from_the_faults_topic(faults_bag, tmp_path):
    """A graph run's bag announces faults on ``faults``; a run-time (parameter) fault is known
    only there, and one still active at the end of the log ends with the log."""
    path = tmp_path / "graph"
    announcements = [(0.2, {"state": "start", "name": "dc_sag (parameter)", "kind": "dc_sag",
                            "source": "parameter"}),
                     (0.4, {"state": "end", "name": "dc_sag (parameter)", "kind": "dc_sag",
                            "source": "parameter"}),
                     (0.7, {"state": "start", "name": "ice", "kind": "road",
                            "source": "parameter"})]
    with bag.BagWriter(path) as w:
        for topic in ("/plant_state", "/speed_ref"):
            cid = w.add_topic(topic, bag.topic_types(faults_bag)[topic])
            for _, _, t_ns, data in bag.read_raw(faults_bag, [topic]):
                w.write(cid, t_ns, data)
        cid = w.add_topic("/faults", "std_msgs/msg/String")
        for t, item in announcements:
            w.write(cid, int(t * 1e9), _string_cdr(json.dumps({"t": t, "x": 0.0, **item})))
    log = open_log(path)
    end = float(log.t[-1])
    assert log.faults == [("dc_sag (parameter)", "dc_sag", 0.2, 0.4), ("ice", "road", 0.7, end)]


def _diagnostic_array_cdr(stamp_s, statuses):
    """CDR of a DiagnosticArray, serialized by rosbags (``statuses``: (level, name, message,
    hardware_id, {key: value}))."""
    from rosbags.typesys import Stores, get_typestore
    ts = get_typestore(Stores.ROS2_KILTED)
    T = ts.types
    ns = int(round(stamp_s * 1e9))
    msg = T["diagnostic_msgs/msg/DiagnosticArray"](
        header=T["std_msgs/msg/Header"](
            stamp=T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9),
            frame_id=""),
        status=[T["diagnostic_msgs/msg/DiagnosticStatus"](
            level=level, name=name, message=message, hardware_id=hw,
            values=[T["diagnostic_msgs/msg/KeyValue"](key=k, value=v) for k, v in kv.items()])
            for level, name, message, hw, kv in statuses])
    return bytes(ts.serialize_cdr(msg, "diagnostic_msgs/msg/DiagnosticArray"))


def test_faults_and_statuses_from_diagnostic_arrays(faults_bag, tmp_path, capsys):
    """A graph run's bag: faults as DiagnosticArray transitions, the nodes' statuses on
    /diagnostics (another vehicle's statuses there are not this bag's)."""
    path = tmp_path / "graph"
    start = {"t": "0.2", "x": "1.5", "state": "start", "name": "sag", "kind": "dc_sag",
             "source": "scenario", "at": "0.2", "voltage": "150.0"}
    end = dict(start, t="0.45", state="end")
    statuses = [
        (0.1, [(0, "halfev/plant", "ok", "/", {"tick": "1000"})]),
        (0.3, [(1, "halfev/plant", "1 active fault(s): sag", "/", {"active_faults.1": "sag"})]),
        (0.3, [(2, "halfev/car2/plant", "lockstep: broken", "/car2", {})]),   # another vehicle
        (0.5, [(0, "halfev/plant", "ok", "/", {"tick": "5000"}),
               (0, "camera: driver", "ok", "/", {})]),                        # another package
        (0.5, [(0, "halfev/driver", "ok", "/", {})]),
    ]
    with bag.BagWriter(path) as w:
        for topic in ("/plant_state", "/speed_ref"):
            cid = w.add_topic(topic, bag.topic_types(faults_bag)[topic])
            for _, _, t_ns, data in bag.read_raw(faults_bag, [topic]):
                w.write(cid, t_ns, data)
        cid = w.add_topic("/faults", "diagnostic_msgs/msg/DiagnosticArray")
        for item, level in ((start, 1), (end, 0)):
            w.write(cid, int(float(item["t"]) * 1e9), _diagnostic_array_cdr(
                float(item["t"]), [(level, "halfev/plant/faults/sag", "", "/", item)]))
        cid = w.add_topic("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray")
        for t, sts in statuses:
            w.write(cid, int(t * 1e9), _diagnostic_array_cdr(t, sts))
    assert open_log(path).faults == [("sag", "dc_sag", 0.2, 0.45)]
    assert cli.main([str(path), "--out", str(tmp_path / "out"), "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["faults"] == [{"name": "sag", "kind": "dc_sag", "start_s": 0.2, "end_s": 0.45}]
    assert s["diagnostics"] == [
        {"node": "/driver", "level": "OK", "message": "ok", "worst_level": "OK",
         "worst_since_s": 0.5, "worst_message": "ok", "statuses": 1},
        {"node": "/plant", "level": "OK", "message": "ok", "worst_level": "WARN",
         "worst_since_s": 0.3, "worst_message": "1 active fault(s): sag", "statuses": 3}]
    assert cli.main([str(path), "--out", str(tmp_path / "out")]) == 0
    text = capsys.readouterr().out
    assert "/plant: WARN from 0.300 s: 1 active fault(s): sag (last: OK: ok)" in text
    assert "/driver" not in text and "car2" not in text


def test_rising_edges_count_periods():
    t = np.arange(0, 0.1, 1e-4)
    six_step = np.clip(np.round(2 * np.sin(2 * np.pi * 50 * t)), -1, 1)   # rests at 0
    assert waveforms.rising_edges(six_step).size in (4, 5)    # 5 periods of 50 Hz in 0.1 s
    assert waveforms.rising_edges(np.zeros(100)).size == 0


def test_long_spans_draw_rms_band_and_one_period(faults_bag):
    log = open_log(faults_bag)
    ax = _figure()
    panel_currents(ax, log, None)
    labels = ax.get_legend_handles_labels()[1]
    assert "RMS of ia, ib, ic" in labels and "ia" not in labels
    assert len(ax.child_axes) == 1          # the inset of one electrical period
    inset_labels = ax.child_axes[0].get_legend_handles_labels()[1]
    assert inset_labels == ["ia", "ib", "ic"]
    line = ax.child_axes[0].get_lines()[0]
    # one period: the inset spans 1/f_e = 2*pi/(p*w) at the speed then (60 km/h)
    t0 = float(ax.child_axes[0].get_title().split("t = ")[1].split(" s")[0])
    w = np.interp(t0, log.t, log.column("wheel_speed"))
    period_ms = 2e3 * np.pi / (12 * w)
    assert line.get_xdata()[-1] == pytest.approx(period_ms, rel=0.05)
    zoomed = _figure()
    panel_currents(zoomed, log, (0.0, 0.02))
    assert {"ia", "ib", "ic"} <= set(zoomed.get_legend_handles_labels()[1])
    assert not zoomed.child_axes
    emf = _figure()
    panel_emf(emf, log, None)
    assert "amplitude max |ea, eb, ec|" in emf.get_legend_handles_labels()[1]


class _EqualRearLog:
    t = np.linspace(0.0, 1.0, 50)

    def column(self, label):
        return np.sin(self.t) * (2.0 if "front" in label else 1.0)


def test_equal_rear_wheels_are_one_line():
    ax = _figure()
    three_wheeler._per_wheel(ax, _EqualRearLog(), None, "tire_force")
    labels = ax.get_legend_handles_labels()[1]
    assert labels == ["front wheel", "rear left = rear right wheel"]
