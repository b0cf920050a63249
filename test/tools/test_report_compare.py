# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""``halfev-report A B ...``: comparison, markers on the time axes, cycle phases, the figure
fixes that can be checked numerically (back-EMF from the Hall edges, binned means), and the
options checked before any bag is read."""

import csv
import json
import math

import numpy as np
import pytest
import yaml

from halfev_ros import contract
from halfev_ros.io import bag, cdr
from halfev_ros.tools.report import cli, compare, markers, waveforms
from halfev_ros.tools.report.draw import binned_mean

LABELS = contract.PLANT_STATE_LABELS
COL = {name: i for i, name in enumerate(LABELS)}
N = 2001                                    # 2 s at 1 kHz


def _scenario_text(name, road="dry"):
    return yaml.safe_dump({"scenario": {"name": name, "vehicle": "half_ev", "road": road,
                                        "initial": {"speed_kmh": 36.0},
                                        "segments": [{"name": "one", "duration": 1.0,
                                                      "hold_kmh": 36.0},
                                                     {"name": "two", "duration": 1.0,
                                                      "hold_kmh": 36.0}]}})


def _params_text(kp):
    return yaml.safe_dump({"/**": {"ros__parameters": {"wheel_radius": 0.28}},
                           "speed_pi": {"ros__parameters": {"kp": kp, "ki": 400.0}}})


def _param_event(node, name, value):
    from rcl_interfaces.msg import Parameter, ParameterEvent, ParameterType, ParameterValue
    ev = ParameterEvent(node=node)
    ev.changed_parameters = [Parameter(name=name, value=ParameterValue(
        type=ParameterType.PARAMETER_DOUBLE, double_value=value))]
    return cdr.serialize(ev)


def _transition(start, goal):
    from lifecycle_msgs.msg import State, TransitionEvent
    return cdr.serialize(TransitionEvent(start_state=State(id=3, label=start),
                                         goal_state=State(id=2, label=goal)))


def _make_bag(path, kp, offset, scenario="flat", road="dry", events=False):
    """A 2 s bag: the vehicle ``offset`` m/s above a 10 m/s reference; 1 kW drawn."""
    t_ns = np.arange(N, dtype=np.int64) * 1_000_000
    state = np.zeros((N, len(LABELS)))
    state[:, COL["vehicle_speed"]] = 10.0 + offset
    state[:, COL["wheel_speed"]] = (10.0 + offset) / 0.28
    state[:, COL["dc_power"]] = 1000.0
    state[:, COL["position"]] = np.linspace(0.0, 20.0, N)
    state[:, COL["pair_current"]] = 10.0 + 5.0 * np.sin(np.arange(N))
    custom = {bag.SCENARIO_NAME_KEY: scenario, bag.SCENARIO_TEXT_KEY: _scenario_text(scenario,
                                                                                    road),
              "halfev.params_yaml": _params_text(kp)}
    with bag.BagWriter(path, metadata=custom) as w:
        w.add_topic("/plant_state", "std_msgs/msg/Float64MultiArray")
        w.write_batch("/plant_state", t_ns,
                      cdr.float64_multiarray(state, cdr.MultiArrayLayout.labelled(LABELS)))
        w.add_topic("/speed_ref", "std_msgs/msg/Float64")
        w.write_batch("/speed_ref", t_ns, cdr.float64(np.full(N, 10.0)))
        if events:
            w.add_topic(bag.PARAMETER_EVENTS, "rcl_interfaces/msg/ParameterEvent")
            w.write(bag.PARAMETER_EVENTS, 1_250_000_000, _param_event("/speed_pi", "kp", 60.0))
            w.add_topic("/speed_pi/transition_event", "lifecycle_msgs/msg/TransitionEvent")
            w.write("/speed_pi/transition_event", 1_500_000_000,
                    _transition("active", "inactive"))
    return path


def _run(capsys, *argv):
    code = cli.main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_comparison_table_legend_and_files(capsys, tmp_path):
    a = _make_bag(tmp_path / "a", 40.0, 0.1)
    b = _make_bag(tmp_path / "b", 60.0, 0.25)
    code, out, err = _run(capsys, a, b, "--out", tmp_path / "o", "--json")
    assert code == 0, err
    data = json.loads(out)
    assert data["differing_keys"] == ["speed_pi.kp"]
    assert [r["differs"] for r in data["runs"]] == [{"speed_pi.kp": 40.0},
                                                    {"speed_pi.kp": 60.0}]
    rows = {(r["segment"], r["metric"]): r for r in data["rows"]}
    for seg in ("one", "two"):
        row = rows[(seg, "mean_abs_speed_error_kmh")]
        # independent: |v - v_ref| in km/h, constant over the segment
        assert row["values"]["A"] == pytest.approx(0.1 * 3.6, rel=1e-9)
        assert row["values"]["B"] == pytest.approx(0.25 * 3.6, rel=1e-9)
        assert row["differences"]["B-A"] == pytest.approx(0.15 * 3.6, rel=1e-9)
    e = rows[("run", "energy_net_Wh")]
    assert e["values"]["A"] == pytest.approx(2000.0 / 3600.0, rel=1e-9)
    assert e["differences"]["B-A"] == pytest.approx(0.0, abs=1e-12)
    # the same table in the files
    assert json.loads((tmp_path / "o" / "comparison.json").read_text()) == data
    with open(tmp_path / "o" / "comparison.csv", newline="") as f:
        table = list(csv.reader(f))
    assert table[0] == ["segment", "metric", "A", "B", "B-A"]
    got = next(r for r in table if r[:2] == ["one", "mean_abs_speed_error_kmh"])
    assert float(got[4]) == pytest.approx(0.15 * 3.6, rel=1e-9)
    for name in list(compare.PANELS) + ["operating_points"]:
        if name == "loads":
            continue
        assert (tmp_path / "o" / f"{name}.png").read_bytes()[:4] == b"\x89PNG"
    # the legend names what differs
    logs = [cli.open_log(p) for p in (a, b)]
    runs, keys = compare.make_runs(logs, [{} for _ in logs])
    assert [r.label() for r in runs] == ["A: speed_pi.kp = 40", "B: speed_pi.kp = 60"]
    # the text form names both runs and the differing key
    code, out, _ = _run(capsys, a, b, "--out", tmp_path / "o2", "--no-figures")
    assert code == 0
    assert "differing keys: speed_pi.kp: A 40, B 60" in out
    assert not list((tmp_path / "o2").glob("*.png"))


def test_scenario_keys_that_differ_are_named(tmp_path):
    a = _make_bag(tmp_path / "a", 40.0, 0.1, road="dry")
    b = _make_bag(tmp_path / "b", 40.0, 0.1, road="wet")
    runs, keys = compare.make_runs([cli.open_log(a), cli.open_log(b)], [{}, {}])
    assert keys == ["scenario.road"]
    assert runs[1].label() == "B: scenario.road = wet"


def test_other_scenario_refused_unless_forced(capsys, tmp_path):
    a = _make_bag(tmp_path / "a", 40.0, 0.1, scenario="flat")
    b = _make_bag(tmp_path / "b", 40.0, 0.2, scenario="hilly")
    code, out, err = _run(capsys, a, b, "--out", tmp_path / "o")
    assert code == 2 and out == ""
    assert len(err.strip().splitlines()) == 1
    assert "another scenario hilly" in err and "--force" in err
    assert not (tmp_path / "o").exists()
    code, out, err = _run(capsys, a, b, "--out", tmp_path / "o", "--force", "--json",
                          "--no-figures")
    assert code == 0, err
    data = json.loads(out)
    assert data["aligned_on_time"] is True
    assert "scenario.name" in data["differing_keys"]


def test_options_are_checked_before_any_bag_is_read(capsys, tmp_path, monkeypatch):
    a = _make_bag(tmp_path / "a", 40.0, 0.1)

    def no_read(*args, **kw):
        raise AssertionError("the bag was read before the options were checked")

    monkeypatch.setattr(cli, "open_log", no_read)
    (tmp_path / "file").write_text("x")
    for argv in ([a, "--out", tmp_path / "file"], [a, a, "--out", tmp_path / "file"],
                 [a, a, "--csv", "duty"], [a, "--force"], [a, a, "--window", "3:1"],
                 [a, tmp_path / "missing"]):
        code, out, err = _run(capsys, *argv, *(["--out", tmp_path / "o"]
                                               if "--out" not in argv else []))
        assert code == 2, argv
        assert len(err.strip().splitlines()) == 1, err
        assert "Traceback" not in err


def test_parameter_and_lifecycle_marks(tmp_path):
    a = _make_bag(tmp_path / "a", 40.0, 0.1, events=True)
    marks = markers.run_marks(a)
    assert marks["parameters"] == [(1.25, "speed_pi.kp = 60")]
    assert marks["lifecycle"] == [(1.5, "speed_pi: active -> inactive")]
    # drawn on every time axis of the figures: a line and its text
    import matplotlib
    matplotlib.use("Agg")
    from matplotlib.figure import Figure
    ax = Figure().subplots()
    markers.draw_marks(ax, marks, None, 0.0, 2.0)
    texts = [t.get_text().strip() for t in ax.texts]
    assert texts == ["speed_pi.kp = 60", "speed_pi: active -> inactive"]
    assert [ln.get_xdata()[0] for ln in ax.lines] == [1.25, 1.5]
    # outside the window: not drawn
    ax = Figure().subplots()
    markers.draw_marks(ax, marks, (0.0, 1.0), 0.0, 2.0)
    assert not ax.texts
    # and in the comparison table's runs
    b = _make_bag(tmp_path / "b", 40.0, 0.1)
    runs, _ = compare.make_runs([cli.open_log(a), cli.open_log(b)], [{}, {}])
    d = compare.comparison_dict(runs, [], [], False)
    assert d["runs"][0]["parameter_changes"] == [{"t": 1.25, "change": "speed_pi.kp = 60"}]
    assert d["runs"][1]["lifecycle_transitions"] == []


def test_hall_emf_matches_the_plant_model():
    """The inset's back-EMF from Hall edges at the current loop equals Ke*w*F(theta) of the
    true angle (constant speed, offset Hall sensors)."""
    from halfev_ros.model.control.commutation import hall_code
    from halfev_ros.model.plant.motor import trapezoid
    ke, w_m, p, offset = 1.3, 50.0, 12, 0.2
    tc = np.arange(0, 0.05, 1e-4)                    # 10 kHz
    theta = p * w_m * tc + 0.3
    codes = np.array([hall_code(x, offset) for x in theta])
    ts = np.arange(0, 0.05, 1e-3)
    got = waveforms.hall_emf_period(tc, codes, ts, np.full(ts.size, w_m), ke, offset, None)
    assert got is not None
    t, e = got
    period = 2 * math.pi / (p * w_m)
    assert t[-1] - t[0] == pytest.approx(period, abs=2e-4)
    true = np.array([ke * w_m * trapezoid(p * w_m * x + 0.3) for x in t])
    # the edges are placed to within half a current-loop step: angle error <= p*w*T/2
    tol = ke * w_m * (6 / math.pi) * (p * w_m * 1e-4 / 2) + 1e-9
    assert np.max(np.abs(e[:, 1] - true)) <= tol
    assert np.max(np.abs(e[:, 1])) == pytest.approx(ke * w_m)


def test_binned_mean_of_a_band():
    t = np.arange(100000) * 1e-4
    # a 1 kHz square wave: 5 samples at 0.9, 5 at 0.1
    y = 0.5 + 0.4 * np.where((np.arange(t.size) // 5) % 2 == 0, 1.0, -1.0)
    tm, ym = binned_mean(t, y)
    assert tm.size > 100
    # a bin holds whole periods but part of one (10 samples): off by at most
    # 0.4 * 10 / samples of the bin (the last bin of the span may be shorter)
    per_bin = t.size / tm.size
    assert np.max(np.abs(ym[:-1] - 0.5)) <= 0.4 * 10 / math.floor(per_bin) + 1e-12
    assert np.mean(ym) == pytest.approx(0.5, abs=0.005)


def test_cycle_phases_in_summary():
    from halfev_ros.config.cycles import cycle_phases
    assert [p[0] for p in cycle_phases("wltc_class3b")] == ["Low", "Medium", "High",
                                                           "Extra High"]
    assert cycle_phases("config/cycles/wltc_class3b.csv")[-1][2] == 1800.0
    assert len(cycle_phases("udds")) == 2 and cycle_phases("hwfet") == ()


def test_wltc_phases_in_the_summary(capsys, tmp_path):
    """A WLTC run at 10 Hz following the cycle exactly: per phase the distance is the
    cycle's own over that phase, the speed error zero, and the energy 1 kW times the phase."""
    from halfev_ros.config.cycles import load_cycle
    tc, vc = load_cycle("wltc_class3b")
    t = np.arange(0, 1800.0, 0.1)
    v = np.interp(t, tc, vc)
    state = np.zeros((t.size, len(LABELS)))
    state[:, COL["vehicle_speed"]] = v
    state[:, COL["wheel_speed"]] = v / 0.28
    state[:, COL["dc_power"]] = 1000.0
    text = yaml.safe_dump({"scenario": {"name": "wltc", "vehicle": "half_ev",
                                        "segments": [{"name": "wltc",
                                                      "cycle": "wltc_class3b"}]}})
    t_ns = np.round(t * 1e9).astype(np.int64)
    with bag.BagWriter(tmp_path / "w", metadata={bag.SCENARIO_NAME_KEY: "wltc",
                                                 bag.SCENARIO_TEXT_KEY: text,
                                                 "halfev.params_yaml": _params_text(40.0)}) as w:
        w.add_topic("/plant_state", "std_msgs/msg/Float64MultiArray")
        w.write_batch("/plant_state", t_ns,
                      cdr.float64_multiarray(state, cdr.MultiArrayLayout.labelled(LABELS)))
        w.add_topic("/speed_ref", "std_msgs/msg/Float64")
        w.write_batch("/speed_ref", t_ns, cdr.float64(v))
    code, out, err = _run(capsys, tmp_path / "w", "--out", tmp_path / "o", "--no-figures")
    assert code == 0, err
    assert "wltc by cycle phase" in out and "Extra High" in out
    s = json.loads((tmp_path / "o" / "summary.json").read_text())
    phases = s["segments"][0]["phases"]
    assert [p["name"] for p in phases] == ["Low", "Medium", "High", "Extra High"]
    bounds = ((0, 589), (589, 1022), (1022, 1477), (1477, 1800))
    for p, (a, b) in zip(phases, bounds, strict=True):
        m = (t >= a) & (t < b)
        assert p["distance_m"] == pytest.approx(np.trapezoid(v[m], t[m]), rel=1e-12)
        assert p["mean_abs_speed_error_kmh"] == 0.0
        assert p["energy_net_Wh"] == pytest.approx(1000.0 * (t[m][-1] - t[m][0]) / 3600.0,
                                                   rel=1e-9)
    # the whole cycle is 23.27 km (config/cycles/README.md)
    assert sum(p["distance_m"] for p in phases) == pytest.approx(23266.0, rel=2e-3)


def test_sweep_axes_have_units():
    from halfev_ros.tools.sweep.figures import axis_label, metric_label
    assert axis_label("speed_pi.kp") == "speed_pi.kp [A s/rad]"
    assert axis_label("plant.mass") == "plant.mass [kg]"
    assert axis_label("plant.pole_pairs") == "plant.pole_pairs [1]"
    assert metric_label("seg.hold.max_abs_speed_error_kmh") == \
        "seg.hold.max_abs_speed_error_kmh [km/h]"
    assert metric_label("peak_pair_current_A") == "peak_pair_current_A [A]"
    assert metric_label("duty_saturation_share") == "duty_saturation_share [1]"
    assert metric_label("Wh_per_km") == "Wh_per_km [Wh/km]"


def test_fx_slip_points_at_their_own_load():
    """The traction figure's operating points are Fx/Fz of each sample's own Fz."""
    from halfev_ros.tools.report import traction

    class FakeLog:
        layout = "half_ev"
        t = np.linspace(0, 1, 5)
        state = {"slip": np.full(5, 0.01), "tire_force": np.array([300., 310, 320, 330, 340]),
                 "normal_load_front": np.array([3000., 3100, 3200, 3300, 3400])}

        def plant_param(self, name):
            return None

    data = traction.traction_data(FakeLog())
    d = data["dry"]
    assert np.array_equal(d["fz_samples"], FakeLog.state["normal_load_front"])
    import matplotlib
    matplotlib.use("Agg")
    from matplotlib.figure import Figure
    ax = Figure().subplots()
    traction._curve_panel(ax, data, traction.DEFAULT_TIRE_MODEL)
    points = [ln for ln in ax.lines if ln.get_label().startswith("operating points")][0]
    assert np.allclose(points.get_ydata(), 0.1)      # 300/3000 ... 340/3400
