# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Fault injection: the fault model, each fault's effect, and the graph reproducing the
offline runner.

Effects are checked against expectations derived independently of the fault
code: the commutation table, the pair-current definition, the motor's
no-load speed ``Vdc / (2 Ke)`` and the tire presets' peak friction.
"""


import numpy as np
import pytest
from diagchecks import last_status, rosbags_statuses

from halfev_ros import contract
from halfev_ros.config import faults
from halfev_ros.config.params import ConfigError, load_config
from halfev_ros.config.scenario import Scenario
from halfev_ros.graph.inprocess import InProcessGraph
from halfev_ros.graph.params import node_parameters, recorder_parameters
from halfev_ros.io import bag
from halfev_ros.model.control.commutation import HIGH_PHASE, LOW_PHASE, pair_current
from halfev_ros.model.faults import FaultSchedule
from halfev_ros.model.offline import check_state
from halfev_ros.sim import runner as sim
from halfev_ros.tools.launch import rejected_notes

ROADS = ("dry", "wet", "snow", "ice")
COL = {name: i for i, name in enumerate(contract.PLANT_STATE_LABELS)}


def _scenario(events, hold_kmh=60.0, duration=0.4, initial_kmh=60.0, segments=None):
    return Scenario(
        {
            "scenario": {
                "name": "fault_test",
                "initial": {"speed_kmh": initial_kmh},
                "wind_kmh": 10.0,
                "road": "dry",
                "segments": segments or [{"duration": duration, "hold_kmh": hold_kmh}],
                "events": events,
            }
        },
        "fault_test.yaml",
    )


@pytest.fixture(scope="module")
def cfg():
    return load_config("half_ev")


def _window(res, t0, t1):
    return (res.t >= t0 - 1e-12) & (res.t < t1 - 1e-12)


def _current_window(res, t0, t1):
    return (res.current_t >= t0 - 1e-12) & (res.current_t < t1 - 1e-12)


# ---- the fault model ---------------------------------------------------------------------
@pytest.mark.parametrize(
    "event, words",
    [
        ({"fault": "melt", "at": 1.0}, ["fault", "melt"]),
        ({"fault": "dc_sag", "voltage": 100.0}, ["at [s] or at_x [m]"]),
        ({"fault": "dc_sag", "at": 1.0, "at_x": 3.0, "voltage": 100.0}, ["exactly one start"]),
        ({"fault": "road", "at": 1.0, "length": 5.0, "road": "ice"}, ["length", "at_x"]),
        ({"fault": "road", "at_x": 1.0, "road": "lava"}, ["road", "lava", "ice"]),
        ({"fault": "hall_stuck", "at": 1.0, "code": 7}, ["code", "1..6"]),
        ({"fault": "hall_invalid", "at": 1.0, "code": 3}, ["code", "0 (000) or 7 (111)"]),
        ({"fault": "current_sensor", "at": 1.0, "gain": -1.0}, ["gain", ">= 0.0"]),
        ({"fault": "current_sensor", "at": 1.0, "phase": "d"}, ["phase", "'d'"]),
        ({"fault": "dc_sag", "at": 1.0}, ["voltage", "fraction"]),
        ({"fault": "dc_sag", "at": 1.0, "voltage": "low"}, ["voltage", "finite number", "'low'"]),
        ({"fault": "dc_sag", "at": 1.0, "duration": 0.0, "voltage": 100.0}, ["duration", "> 0"]),
        (
            {"fault": "dc_sag", "at": 1.0, "voltage": 100.0, "colour": "red"},
            ["unknown key", "colour"],
        ),
    ],
)
def test_bad_events_are_refused_naming_event_and_key(event, words):
    with pytest.raises(ConfigError) as err:
        _scenario([{"fault": "dc_sag", "at": 0.1, "voltage": 200.0}, event])
    text = str(err.value)
    assert "fault_test.yaml" in text and "event 2" in text
    for w in words:
        assert w in text, text


def test_events_must_be_a_list():
    with pytest.raises(ConfigError, match="events must be a list"):
        _scenario({"fault": "dc_sag"})


def test_schedule_time_and_position_windows():
    evs = faults.parse_events(
        [
            {"fault": "dc_sag", "at": 0.002, "duration": 0.003, "fraction": 0.5},
            {"fault": "road", "at_x": 10.0, "length": 2.0, "road": "ice"},
            {"fault": "hall_stuck", "at_x": 11.0, "duration": 0.002},
        ],
        "t",
        ROADS,
    )
    fs = FaultSchedule(evs, nominal_vdc=300.0)
    seen = []
    for j in range(10):
        t = j * 1e-3
        x = 9.0 + j * 0.5  # 9.0, 9.5, 10.0, ... 13.5 m
        changes = fs.update(t, x, lambda: 4)
        seen.append((fs.vdc, fs.road, fs.sensor.hall if fs.sensor else None))
        for c in changes:
            assert c["t"] == t and c["x"] == x
    assert [s[0] for s in seen] == [None, None, 150.0, 150.0, 150.0, None, None, None, None, None]
    # ice on [10, 12) m
    assert [s[1] for s in seen] == [None, None, "ice", "ice", "ice", "ice", None, None, None, None]
    # stuck from x >= 11 m (t = 4 ms) for 2 ms, frozen at the code read then
    assert [s[2] for s in seen] == [None, None, None, None, 4, 4, None, None, None, None]
    assert [(c["name"], c["state"]) for c in fs.log] == [
        ("dc_sag", "start"),
        ("road", "start"),
        ("hall_stuck", "start"),
        ("dc_sag", "end"),
        ("road", "end"),
        ("hall_stuck", "end"),
    ]


def test_current_faults_compose_and_manual_faults_override():
    fs = FaultSchedule(
        faults.parse_events(
            [
                {"fault": "current_sensor", "at": 0.0, "phase": "all", "gain": 2.0},
                {"fault": "current_sensor", "at": 0.0, "phase": "b", "offset": 1.0, "gain": 3.0},
                {"fault": "road", "at": 0.0, "road": "wet"},
            ],
            "t",
            ROADS,
        )
    )
    fs.update(0.0, 0.0, lambda: 4)
    # b: 3*(2*i) + 1; a, c: 2*i
    assert fs.sensor.currents(1.0, 1.0, 1.0) == (2.0, 7.0, 2.0)
    assert fs.road == "wet"
    fs.set_manual("road", {"road": "ice"})
    fs.set_manual("hall_invalid", {"code": 7})
    assert fs.road == "wet"  # only at the next tick
    changes = fs.update(0.001, 0.0, lambda: 4)
    assert [(c["kind"], c["state"], c["source"]) for c in changes] == [
        ("road", "start", "parameter"),
        ("hall_invalid", "start", "parameter"),
    ]
    assert fs.road == "ice" and fs.sensor.code(4) == 7
    fs.set_manual("road", None)
    fs.update(0.002, 0.0, lambda: 4)
    assert fs.road == "wet"


def test_check_state_names_what_diverged():
    y = np.zeros(23)
    assert check_state(y, 0.28, 6000.0, 150.0) is None
    y[1] = 7000.0
    assert "phase current b" in check_state(y, 0.28, 6000.0, 150.0)
    y[1] = 0.0
    y[4] = 1000.0  # 280 m/s at the rim
    assert "wheel speed" in check_state(y, 0.28, 6000.0, 150.0)
    y[4] = float("nan")
    assert "non-finite" in check_state(y, 0.28, 6000.0, 150.0)


# ---- each fault's effect in the offline runner ---------------------------------------------
def test_current_offset_biases_the_measured_pair_current_by_sector(cfg):
    offset = 10.0
    res = sim.run(
        cfg,
        _scenario(
            [
                {
                    "fault": "current_sensor",
                    "at": 0.1,
                    "duration": 0.2,
                    "phase": "a",
                    "offset": offset,
                }
            ]
        ),
    )
    state = res.state
    k = np.arange(len(res.t)) * 10  # first current tick of each speed tick
    measured = np.array([pair_current(int(h), *c)
                         for h, c in zip(res.hall[k], res.currents[k], strict=True)])
    true = state[:, COL["pair_current"]]
    bias = measured - true
    # expectation from I = (i_high - i_low)/2: +offset/2 where a is high, -offset/2 where low
    expect = np.where(
        HIGH_PHASE[res.hall[k]] == 0,
        offset / 2,
        np.where(LOW_PHASE[res.hall[k]] == 0, -offset / 2, 0.0),
    )
    inside = _window(res, 0.1, 0.3)
    assert np.allclose(bias[inside], expect[inside], atol=1e-9)
    assert np.allclose(bias[~inside], 0.0, atol=1e-9)
    assert np.any(expect[inside] > 0) and np.any(expect[inside] < 0)
    # the ECU regulates the misread current: the true torque ripples by about 2*Kt*offset/2
    tq = state[:, COL["motor_torque"]]
    before, during = tq[_window(res, 0.02, 0.1)], tq[_window(res, 0.15, 0.3)]
    assert np.ptp(during) > np.ptp(before) + 0.5 * 2 * 1.3 * offset / 2


def test_current_gain_error_scales_the_regulated_current(cfg):
    res = sim.run(
        cfg,
        _scenario(
            [{"fault": "current_sensor", "at": 0.05, "phase": "all", "gain": 1.25}], duration=0.3
        ),
    )
    k = np.arange(len(res.t)) * 10
    measured = np.array([pair_current(int(h), *c)
                         for h, c in zip(res.hall[k], res.currents[k], strict=True)])
    true = res.state[:, COL["pair_current"]]
    m = _window(res, 0.06, 0.3)
    assert np.allclose(measured[m], 1.25 * true[m], rtol=1e-9, atol=1e-9)


def test_stuck_hall_gives_a_torque_dip(cfg):
    res = sim.run(
        cfg, _scenario([{"fault": "hall_stuck", "at": 0.1, "duration": 0.03}], duration=0.3)
    )
    h = res.hall[_current_window(res, 0.1, 0.13)]
    assert np.all(h == h[0])
    # the rotor turns through about 6 sectors in 30 ms at 60 km/h: the frozen pair loses torque
    tq = res.column("motor_torque")
    steady = np.mean(tq[_window(res, 0.05, 0.1)])
    assert steady > 30.0
    assert np.min(tq[_window(res, 0.1, 0.13)]) < 0.0
    assert np.mean(tq[_window(res, 0.1, 0.13)]) < 0.5 * steady
    # after the fault the drive recovers its torque and the true Hall codes come back
    assert abs(np.mean(tq[_window(res, 0.25, 0.3)]) - steady) < 0.3 * steady


def test_invalid_hall_opens_every_switch(cfg):
    res = sim.run(
        cfg,
        _scenario(
            [{"fault": "hall_invalid", "at": 0.1, "duration": 0.02, "code": 7}], duration=0.2
        ),
    )
    cw = _current_window(res, 0.1, 0.12)
    assert np.all(res.hall[cw] == 7)
    assert np.all(res.gates[cw] == 0.0)
    assert np.any(res.gates[~cw] > 0.0)
    # the back-EMF (line 2*Ke*w ~ 155 V) is below Vdc: the diodes stop conducting, currents reach 0
    assert np.all(np.abs(res.currents[cw][-10:]) < 1e-9)
    tq = res.column("motor_torque")[_window(res, 0.11, 0.12)]
    assert np.all(np.abs(tq) < 1e-6)


def test_dc_sag_limits_the_speed(cfg):
    vdc_sag = 100.0
    sag = [{"fault": "dc_sag", "at": 0.0, "voltage": vdc_sag}]
    # ramp from 30 to 42 km/h: without the sag the drive follows
    segs = [{"duration": 3.0, "ramp_kmh": [30.0, 42.0], "ramp_time": 2.5}]
    ok = sim.run(cfg, _scenario([], segments=segs, initial_kmh=30.0))
    sagged = sim.run(cfg, _scenario(sag, segments=segs, initial_kmh=30.0))
    assert ok.column("vehicle_speed")[-1] * 3.6 > 41.5
    # the wheel cannot turn faster than the no-load speed Vdc / (2 Ke) with the pair at u = 1
    w_no_load = vdc_sag / (2 * 1.3)
    assert np.max(sagged.column("wheel_speed")[100:]) < w_no_load
    assert sagged.column("vehicle_speed")[-1] * 3.6 < w_no_load * 0.28 * 3.6 < 40.0
    # the bus the plant reports is the sagged one: DC power / DC current = Vdc
    i_dc, p_dc = sagged.column("dc_current"), sagged.column("dc_power")
    m = np.abs(i_dc) > 1.0
    assert m.sum() > 100 and np.allclose(p_dc[m] / i_dc[m], vdc_sag)


def test_ice_patch_by_position_raises_the_slip(cfg):
    # accelerating: the demanded tire force (about 1 kN) exceeds what ice carries (mu about 0.1)
    # 5 km/h per s over the whole segment (a ramp may not outlast its segment)
    segs = [{"duration": 0.6, "ramp_kmh": [60.0, 63.0], "ramp_time": 0.6}]
    patch = [{"fault": "road", "at_x": 3.0, "length": 4.0, "road": "ice"}]
    res = sim.run(cfg, _scenario(patch, segments=segs))
    dry = sim.run(cfg, _scenario([], segments=segs))
    x = res.column("position")
    on_ice = (x >= 3.0) & (x < 7.0)
    assert on_ice.sum() > 100
    mu = res.column("road_peak_mu")
    assert np.all(mu[on_ice] < 0.2) and np.all(mu[x < 3.0] > 1.0)
    slip, slip_dry = res.column("slip"), dry.column("slip")
    assert np.max(slip[on_ice]) > 2.5 * np.max(slip_dry[on_ice])
    # ... and the car gains less speed there than on the dry road
    acc, acc_dry = res.column("acceleration"), dry.column("acceleration")
    assert np.mean(acc[on_ice]) < 0.6 * np.mean(acc_dry[on_ice])
    # the tire force on ice stays at or below the ice peak (mu * Fz)
    fz = res.column("normal_load_front")
    assert np.all(
        res.column("tire_force")[on_ice] <= 1.03 * mu[on_ice] * fz[on_ice]
    )  # peak mu at the static load
    kinds = [(f["kind"], f["state"]) for f in res.meta["faults"]]
    assert kinds == [("road", "start"), ("road", "end")]


def test_demo_scenario_loads_with_every_fault():
    sc = Scenario.load("faults_demo")
    assert sorted({e.kind for e in sc.events}) == sorted(faults.KINDS)


# ---- the graph -----------------------------------------------------------------------------
GRAPH_EVENTS = [
    {"fault": "hall_stuck", "at": 0.010, "duration": 0.004},
    {"fault": "hall_invalid", "at": 0.020, "duration": 0.003},
    {
        "fault": "current_sensor",
        "at": 0.026,
        "duration": 0.008,
        "phase": "b",
        "offset": -3.0,
        "gain": 1.2,
    },
    {"fault": "dc_sag", "at": 0.036, "duration": 0.005, "fraction": 0.5},
    {"fault": "road", "at_x": 0.70, "length": 0.1, "road": "ice"},
]


# Graph tests run in their own namespaces: DDS keeps destroyed nodes in the graph for a moment,
# and a later test in the root namespace must not take them for its own graph.
NS = "/fault_graph"


def _run_graph(tmp_path, context, scenario, duration, extra_topics=("faults", "/diagnostics")):
    cfg = load_config(scenario.vehicle)
    params = node_parameters(cfg, scenario, duration=duration, record=True, start_delay=0.5)
    # an in-memory scenario: the nodes load it from a file like any user scenario
    out = str(tmp_path / "bag")
    rec = recorder_parameters(cfg, scenario, out)
    rec["topics"] = [t.name for t in contract.TOPICS] + list(extra_topics)
    rec["rescan_period"] = 0.05
    graph = InProcessGraph([(NS, params)], [(NS, rec)], context=context)
    try:
        failed = graph.spin(wall_limit=120)
        assert not failed, [n.failure for n in failed]
        plant = graph.plants[0]
        log = list(plant.faults.log)
        notes = rejected_notes(graph)   # what halfev-launch lists at the end
    finally:
        graph.shutdown()
    return out, log, notes


def _write_scenario(tmp_path, events, duration):
    import yaml

    path = tmp_path / "faults.yaml"
    path.write_text(
        yaml.safe_dump(
            {
                "scenario": {
                    "name": "graph_faults",
                    "initial": {"speed_kmh": 60.0},
                    "wind_kmh": 10.0,
                    "road": "dry",
                    "segments": [{"duration": duration, "hold_kmh": 60.0}],
                    "events": events,
                }
            }
        )
    )
    return Scenario.load(str(path))


@pytest.mark.graph
def test_graph_with_faults_matches_offline_and_logs_the_faults(tmp_path, rclpy_context):
    sc = _write_scenario(tmp_path, GRAPH_EVENTS, 0.05)
    cfg = load_config("half_ev")
    res = sim.run(cfg, sc)
    assert len(res.meta["faults"]) == 10  # every event started and ended inside the run
    out, log, notes = _run_graph(tmp_path, rclpy_context, sc, 0.05)
    # the invalid Hall code (3 ms = 30 current-loop ticks) is rejected by both its readers
    assert sorted(notes) == [f"{NS}/{n}: 30 'hall' message(s) rejected (malformed, out of range "
                             "or an invalid Hall code)" for n in ("commutation", "current_pi")]
    pairs = (
        ("phase_currents", res.currents),
        ("duty", res.duty),
        ("gates", res.gates),
        ("plant_state", res.published_state),
        ("current_ref", res.current_ref),
    )
    for name, ref in pairs:
        got = bag.read_arrays(out, f"{NS}/{name}").data
        assert got.shape == ref.shape and np.array_equal(got, ref), (
            f"{name} differs from the offline runner"
        )
    h = bag.read_arrays(out, f"{NS}/hall").data.astype(int)
    assert np.array_equal(h[:, 0] * 4 + h[:, 1] * 2 + h[:, 2], res.hall)
    # the sag is on the bus the plant reports
    bus = [m.voltage for topic, _, _, m in bag.read_messages(out, topics=[f"{NS}/dc_bus"])]
    assert min(bus) == pytest.approx(150.0) and max(bus) == pytest.approx(300.0)
    # every start and end is in the bag, in order, with the sim time of the transition: read
    # by rosbags (DiagnosticArray, one status per transition, WARN at a start, OK at an end)
    recorded = rosbags_statuses(out, f"{NS}/faults")
    assert [(st.values["kind"], st.values["state"]) for _, _, st in recorded] == [
        (f["kind"], f["state"]) for f in res.meta["faults"]
    ]
    times = [f["t"] for f in res.meta["faults"]]
    assert [float(st.values["t"]) for _, _, st in recorded] == times   # exact
    assert [float(st.values["x"]) for _, _, st in recorded] == [f["x"] for f in res.meta["faults"]]
    assert [stamp for _, stamp, _ in recorded] == [round(t * 1e9) for t in times]
    assert [st.level for _, _, st in recorded] == [
        1 if f["state"] == "start" else 0 for f in res.meta["faults"]]
    first = recorded[0][2]
    assert first.name == f"halfev{NS}/plant/faults/{res.meta['faults'][0]['name']}"
    assert first.hardware_id == NS and first.values["duration"] == "0.004"
    assert first.message.startswith("fault started: ") and "(hall_stuck)" in first.message
    assert len(log) == 10
    _check_plant_statuses(out, res.meta["faults"])


def _check_plant_statuses(out, transitions):
    """The plant's statuses on /diagnostics: WARN naming the active faults while faults are
    active (levels and key-values decoded by rosbags), OK with none at the end."""
    statuses = [st for _, _, st in rosbags_statuses(out, "/diagnostics")
                if st.name == f"halfev{NS}/plant"]
    assert statuses and all(st.hardware_id == NS for st in statuses)
    for st in statuses:
        active = [v for k, v in st.values.items() if k.startswith("active_faults.")]
        assert int(st.values["active_fault_count"]) == len(active)
        assert st.level == (1 if active else 0), (st.message, active)
        if active:
            assert f"{len(active)} active fault(s): {', '.join(active)}" in st.message
            assert set(active) <= {f["name"] for f in transitions}
    last = statuses[-1]
    assert last.message == "ok" and int(last.values["tick"]) > 0
    assert float(last.values["sim_time"]) == pytest.approx(0.05)


@pytest.mark.graph
def test_more_than_twenty_faults_are_all_reported(tmp_path, rclpy_context):
    """25 faults active at once: every start is on ``faults``, and the plant's last status on
    /diagnostics lists all 25 (WARN, names in start order), nothing cut off."""
    n = 25
    events = [{"fault": "dc_sag", "name": f"sag {i:02d}", "at": 0.005 + 0.001 * i,
               "voltage": 290.0 - i} for i in range(n)]
    sc = _write_scenario(tmp_path, events, 0.05)
    out, log, _ = _run_graph(tmp_path, rclpy_context, sc, 0.05)
    names = [e["name"] for e in events]
    assert [f["name"] for f in log] == names
    recorded = rosbags_statuses(out, f"{NS}/faults")
    assert [st.values["name"] for _, _, st in recorded] == names
    assert all(st.level == 1 and st.values["state"] == "start" for _, _, st in recorded)
    last = last_status(rosbags_statuses(out, "/diagnostics"), f"halfev{NS}/plant")
    assert last.level == 1 and last.values["active_fault_count"] == str(n)
    assert [last.values[f"active_faults.{i}"] for i in range(1, n + 1)] == names
    assert [last.values[f"active_fault_kinds.{i}"] for i in range(1, n + 1)] == ["dc_sag"] * n
    assert last.message == f"{n} active fault(s): " + ", ".join(names)


@pytest.mark.graph
def test_a_failed_node_reports_error_with_its_reason(tmp_path, rclpy_context):
    """A diverged state stops the plant: its last status on /diagnostics (recorded, read by
    rosbags) is ERROR with the failure, as it stops; the others are not ERROR."""
    sc = _write_scenario(tmp_path, [], 0.05)
    cfg = load_config(sc.vehicle)
    params = node_parameters(cfg, sc, duration=0.05, record=True, start_delay=0.5)
    params["plant"]["divergence_current"] = 1.0   # A: the first speed-loop tick is beyond it
    out = str(tmp_path / "bag")
    rec = recorder_parameters(cfg, sc, out)
    rec["rescan_period"] = 0.05
    graph = InProcessGraph([(NS, params)], [(NS, rec)], context=rclpy_context)
    try:
        failed = graph.spin(wall_limit=120)
        plant = graph.plants[0]
        assert failed == [plant] and "numerical divergence" in plant.failure
        status = plant.guard.status()
        assert status.level == b"\x02" and status.message == plant.failure
    finally:
        graph.shutdown()
    statuses = rosbags_statuses(out, "/diagnostics")
    last = last_status(statuses, f"halfev{NS}/plant")
    assert last.level == 2 and last.message.startswith("numerical divergence at tick")
    assert all(st.level < 2 for _, _, st in statuses if st.name != f"halfev{NS}/plant")


@pytest.mark.graph
def test_each_vehicles_bag_keeps_every_status_told_apart_by_hardware_id(tmp_path, rclpy_context):
    """Two vehicles: /diagnostics is shared, so each recorder records both vehicles' statuses
    (hardware_id /fv1 or /fv2); the report of a bag summarises its own vehicle's nodes."""
    from halfev_ros.tools.report.log import open_log
    from halfev_ros.tools.report.summary import summarize
    sc = _write_scenario(tmp_path, [{"fault": "dc_sag", "at": 0.01, "voltage": 280.0}], 0.03)
    cfg = load_config(sc.vehicle)
    vehicles, recs = [], []
    for i, ns in enumerate(("/fv1", "/fv2")):
        vehicles.append((ns, node_parameters(cfg, sc, duration=0.03, record=True,
                                             publish_clock=(i == 0), start_delay=0.5)))
        rec = recorder_parameters(cfg, sc, str(tmp_path / ns.strip("/")))
        rec["rescan_period"] = 0.05
        recs.append((ns, rec))
    graph = InProcessGraph(vehicles, recs, context=rclpy_context)
    try:
        failed = graph.spin(wall_limit=120)
        assert not failed, [n.failure for n in failed]
    finally:
        graph.shutdown()
    for ns in ("/fv1", "/fv2"):
        out = tmp_path / ns.strip("/")
        statuses = [st for _, _, st in rosbags_statuses(out, "/diagnostics")]
        plants = {st.name: st.hardware_id for st in statuses if st.name.endswith("/plant")}
        assert plants == {"halfev/fv1/plant": "/fv1", "halfev/fv2/plant": "/fv2"}
        assert all(st.hardware_id == "/" + st.name.split("/")[1] for st in statuses)
        mine = summarize(open_log(out))["diagnostics"]
        assert [d["node"] for d in mine] == [f"{ns}/{n}" for n in
                                             ("commutation", "current_pi", "driver", "plant",
                                              "speed_pi")]
        plant = mine[3]
        assert plant["worst_level"] == "WARN" and plant["worst_message"] == (
            "1 active fault(s): dc_sag")


@pytest.mark.graph
def test_fault_injected_through_the_parameter_service(tmp_path, rclpy_context):
    """``ros2 param set /plant fault_road ice`` during a run: the road changes from the next
    speed tick."""
    import rclpy
    from rcl_interfaces.msg import Parameter as ParamMsg
    from rcl_interfaces.msg import ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters
    from rosgraph_msgs.msg import Clock

    from halfev_ros.nodes.qos import TICK_QOS

    sc = _write_scenario(tmp_path, [], 0.3)
    cfg = load_config("half_ev")
    params = node_parameters(cfg, sc, duration=0.3)
    graph = InProcessGraph([("/param_graph", params)], [], context=rclpy_context)
    probe = rclpy.create_node("param_probe", namespace="/param_graph", context=rclpy_context)
    graph.executor.add_node(probe)
    try:
        plant = graph.plants[0]
        cli = probe.create_client(SetParameters, "/param_graph/plant/set_parameters")
        assert cli.wait_for_service(timeout_sec=30)

        def request(name, value):
            return SetParameters.Request(
                parameters=[
                    ParamMsg(
                        name=name,
                        value=ParameterValue(
                            type=ParameterType.PARAMETER_STRING, string_value=value
                        ),
                    )
                ]
            )

        fut = cli.call_async(request("fault_road", "lava"))
        graph.executor.spin_until_future_complete(fut, timeout_sec=30)
        r = fut.result().results[0]
        assert not r.successful and "fault_road" in r.reason and "lava" in r.reason
        sent = []

        def on_clock(msg):
            # 50 ms into the run, like a user's ``ros2 param set``: served between two ticks
            if not sent and msg.clock.nanosec >= 50_000_000:
                sent.append(cli.call_async(request("fault_road", "ice")))

        probe.create_subscription(Clock, "/clock", on_clock, TICK_QOS)
        failed = graph.spin(wall_limit=120)
        assert not failed, [n.failure for n in failed]
        assert sent and sent[0].done() and sent[0].result().results[0].successful
        started = [f for f in plant.faults.log if f["state"] == "start"]
        assert (
            len(started) == 1
            and started[0]["source"] == "parameter"
            and started[0]["road"] == "ice"
        )
        t_ice = started[0]["t"]
        assert 0.05 <= t_ice < 0.3
        diag = plant.guard.diagnostics()
        assert diag["active_faults"] == ["road (parameter)"]
        mu = plant.plant.aux[COL["road_peak_mu"]]
        assert mu < 0.2
    finally:
        graph.executor.remove_node(probe)
        probe.destroy_node()
        graph.shutdown()
