# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Speed feedforward, speed feedback choice and the current measurement.

The targets are checked on the offline runner's arrays of paper_2022 with formulas
written here (overshoot, settling, steady-state error), against the plain PI; the
lockstep graph must equal the offline runner with the new paths on.
"""

import numpy as np
import pytest

from halfev_ros.config.params import load_config
from halfev_ros.config.scenario import Scenario
from halfev_ros.io import bag
from halfev_ros.model.control import commutation
from halfev_ros.model.control.commutation import (
    decode_gates,
    incoming_current,
    pair_current,
    torque_current,
)
from halfev_ros.model.control.pi import PIController, current_pi_sample, pi_step
from halfev_ros.model.control.speed import SpeedLoop, ramp_feedforward_gain
from halfev_ros.model.plant import kernel as K
from halfev_ros.model.plant.layout import AUX_MOTOR_TORQUE
from halfev_ros.sim import runner, summary

KMH = 3.6
RAMP = 8.0        # s, ramp time of every paper_2022 ramp
SEGMENT = 12.0    # s


def _paper(overrides=None):
    sc = Scenario.load("paper_2022")
    return runner.run(load_config("half_ev", overrides), sc, record_current=False)


@pytest.fixture(scope="module")
def default_run():
    return _paper()


@pytest.fixture(scope="module")
def plain_pi_run():
    return _paper({"speed_pi": {"feedforward": "none"}})


def _after_ramps(res, speed="vehicle"):
    """[(segment name, sign, speed error after the ramp [km/h], its times [s])] of the
    vehicle speed or (``speed="wheel"``) of the driven wheel's speed ``r*w``."""
    r = res.config["plant"]["wheel_radius"]
    measured = (res.column("vehicle_speed") if speed == "vehicle"
                else res.column("wheel_speed") * r)
    err = (measured - res.speed_ref) * KMH
    out = []
    for i, seg in enumerate(res.scenario.segments):
        if not seg.name.startswith(("accelerate", "decelerate")):
            continue
        end = i * SEGMENT + RAMP
        m = (res.t >= end) & (res.t < (i + 1) * SEGMENT)
        out.append((seg.name, 1.0 if seg.name.startswith("acc") else -1.0, err[m],
                    res.t[m] - end))
    return out


def _overshoot_and_settling(sign, err, t):
    bad = np.nonzero(np.abs(err) >= 0.05)[0]
    return float((sign * err).max()), (float(t[bad[-1]]) + 1e-3 if len(bad) else 0.0)


def _steady_errors(res):
    """Mean vehicle-speed error [km/h] over the last 2 s of every segment."""
    err = (res.column("vehicle_speed") - res.speed_ref) * KMH
    return [float(err[(res.t >= (i + 1) * SEGMENT - 2.0) & (res.t < (i + 1) * SEGMENT)].mean())
            for i in range(len(res.scenario.segments))]


@pytest.fixture(scope="module")
def wheel_feedback_run():
    return _paper({"speed_pi": {"feedback": "wheel"}})


def test_default_has_no_vehicle_overshoot_and_settles_fast(default_run, plain_pi_run):
    """Default (vehicle feedback, ramp feedforward): the vehicle speed, what the summary's
    ``overshoot_kmh`` measures, passes no ramp's end by 0.05 km/h and is inside 0.05 km/h
    within 0.3 s; the plain PI (still selectable) overshoots every ramp."""
    assert default_run.config["speed_pi"]["feedback"] == "vehicle"
    ramps = _after_ramps(default_run)
    assert len(ramps) == 5
    for name, sign, err, t in ramps:
        over, settle = _overshoot_and_settling(sign, err, t)
        assert over < 0.05, (name, over)
        assert settle < 0.3, (name, settle)
    for seg in summary.segment_metrics(default_run)[:5]:
        assert seg["overshoot_kmh"] < 0.05, seg["name"]
        assert seg["settled_max_speed_error_kmh"] < 0.05, seg["name"]
    for name, sign, err, t in _after_ramps(plain_pi_run):
        assert _overshoot_and_settling(sign, err, t)[0] > 0.15, name


def test_wheel_feedback_holds_the_wheel_and_the_vehicle_runs_the_slip_below(
        default_run, wheel_feedback_run):
    """``feedback: wheel`` (paper 1's loop): the same targets on ``r*w``; the vehicle then
    settles below the reference by the traction slip, which the summary's vehicle-speed
    overshoot counts after the decelerations."""
    for name, sign, err, t in _after_ramps(wheel_feedback_run, "wheel"):
        over, settle = _overshoot_and_settling(sign, err, t)
        assert over < 0.05, (name, over)
        assert settle < 0.3, (name, settle)
    assert max(abs(e) for e in _steady_errors(default_run)) < 0.05
    steady = _steady_errors(wheel_feedback_run)
    assert min(steady) < -0.2 and max(steady) < 0.0    # the slip, always below
    decel = [g for g in summary.segment_metrics(wheel_feedback_run)
             if g["name"].startswith("decelerate")]
    assert all(g["overshoot_kmh"] > 0.05 for g in decel)


def _hold_torque(res, i):
    """Motor torque samples [N m] of the hold closing ramp segment ``i`` (from 1 s after the
    ramp to the segment's end)."""
    m = (res.t >= i * SEGMENT + RAMP + 1.0) & (res.t < (i + 1) * SEGMENT)
    return res.column("motor_torque")[m]


def test_incoming_phase_measurement_halves_the_torque_ripple(default_run):
    pair = _paper({"current_pi": {"measurement": "pair"}})
    for i in range(5):   # the 80 and 60 km/h holds after the ramps
        now, before = _hold_torque(default_run, i), _hold_torque(pair, i)
        assert now.std() < 0.5 * before.std(), i
        assert np.ptp(now) < 0.5 * np.ptp(before), i
        assert abs(now.mean() - before.mean()) < 0.01 * before.mean()   # same mean torque


def _hold_with_law(speed_kmh, slope_deg, overlap, duration=3.0, settle=2.0):
    """Motor torque [N m] of a steady wet hold (head wind 10 km/h, as paper_2022) sampled
    at 1 kHz from ``settle`` s on, the cascade run tick by tick here with the six-step
    decoder or the overlap law (:func:`commutation.overlap_gates`) at the commutation."""
    sc = Scenario({"scenario": {
        "name": "hold", "vehicle": "half_ev", "initial": {"speed_kmh": speed_kmh},
        "road": "wet", "slope_deg": slope_deg, "wind_kmh": 10.0,
        "segments": [{"name": "hold", "duration": duration, "road": "wet",
                      "hold_kmh": speed_kmh, "slope_deg": slope_deg}]}})
    cfg = load_config("half_ev")
    loop = runner._Loop(cfg, sc)
    loop.set_environment(0.0)
    y, p, env = loop.plant.y, loop.plant.p, loop.plant.env
    plant = cfg["plant"]
    n, dt = loop.n_ratio, loop.period_ns / 1e9
    op = np.zeros(commutation.N_OVERLAP_PARAMS)
    op[[commutation.OP_KE, commutation.OP_RS, commutation.OP_LC, commutation.OP_POLES,
        commutation.OP_DT, commutation.OP_VDC]] = (
        plant["emf_constant"], plant["phase_resistance"], plant["phase_inductance"],
        plant["pole_pairs"], dt, plant["dc_voltage"])
    state = np.zeros(commutation.N_OVERLAP_STATE)
    aux, gates, torque = np.zeros(len(loop.plant.aux)), np.zeros(6), []
    for j in range(int(round(duration * 1000))):
        K.evaluate(y, p, env, aux)
        if j >= settle * 1000:
            torque.append(aux[AUX_MOTOR_TORQUE])
        i_ref = loop.speed.update(speed_kmh / KMH, y[K.Y_W], y[K.Y_V])
        for k in range(n):
            code = K.sensor_hall(y, p)
            ia, ib, ic = y[K.Y_IA], y[K.Y_IB], y[K.Y_IC]
            u = current_pi_sample(loop.cpi.state, loop.cpi.p, code, ia, ib, ic, i_ref)
            if overlap:
                commutation.overlap_gates(code, u, ia, ib, ic, gates, op, state)
            else:
                decode_gates(code, u, gates)
            K.advance(y, p, env, gates, (j * n + k) * dt, dt)
    return np.array(torque)


def test_overlap_law_halves_the_slope_hold_ripple_and_leaves_the_level_holds():
    """On the 3 degree hold (174 N m at 80 km/h, Vdc = 300 V < 4E = 413 V) slowing the
    outgoing phase's decay about halves the commutation ripple; on the level holds the
    commutation ends within one tick, the law does not act and the torque is unchanged."""
    before, after = _hold_with_law(80.0, 3.0, False), _hold_with_law(80.0, 3.0, True)
    assert after.std() < 0.55 * before.std()
    assert np.ptp(after) < 0.5 * np.ptp(before)
    assert after.mean() == pytest.approx(before.mean(), rel=0.005)
    for speed in (60.0, 80.0):
        assert np.array_equal(_hold_with_law(speed, 0.0, True),
                              _hold_with_law(speed, 0.0, False)), speed


def _slope_hold(events=()):
    return Scenario({"scenario": {
        "name": "slope hold", "vehicle": "half_ev", "initial": {"speed_kmh": 80.0},
        "road": "wet", "slope_deg": 3.0, "wind_kmh": 10.0, "events": list(events),
        "segments": [{"name": "hold", "duration": 0.1, "road": "wet", "hold_kmh": 80.0,
                      "slope_deg": 3.0}]}})


def test_overlap_runs_alike_on_every_path_of_the_offline_runner():
    """``commutation.overlap`` in the runner: compiled speed ticks, Python speed ticks (a
    fault scheduled) and the sensor-fault ticks (the law on the reported currents) carry
    one law state between them; a current sensor that reads true gives the run without
    faults bit for bit, and the law acts (gates off the six-step table)."""
    cfg = load_config("half_ev", {"commutation": {"overlap": True}})
    clean = runner.run(cfg, _slope_hold())
    true_sensor = {"fault": "current_sensor", "at": 0.03, "duration": 0.04, "phase": "all",
                   "gain": 1.0}
    faulted = runner.run(cfg, _slope_hold([true_sensor]))
    assert faulted.meta["faults"]    # the Python paths ran
    for name in ("gates", "currents", "duty", "state"):
        assert np.array_equal(getattr(faulted, name), getattr(clean, name)), name
    table = np.zeros(6)
    window = (clean.current_t >= 0.03) & (clean.current_t < 0.07)
    acted = 0
    for code, u, g in zip(clean.hall[window], clean.duty[window], clean.gates[window],
                          strict=True):
        decode_gates(int(code), u, table)
        acted += not np.array_equal(table, g)
    assert acted > 20, acted   # measured: 37 ticks, one per commutation in the window
    off = runner.run(load_config("half_ev"), _slope_hold())
    assert not np.array_equal(off.gates, clean.gates)


def test_ramp_feedforward_gain_is_the_inertial_current():
    plant = load_config("half_ev")["plant"]
    r, kt = plant["wheel_radius"], plant["emf_constant"]
    accel = 0.5
    torque = plant["wheel_inertia"] * accel / r + r * plant["mass"] * accel   # N m
    assert ramp_feedforward_gain(plant) * accel == pytest.approx(torque / (2.0 * kt))


def test_speed_loop_without_feedforward_is_the_plain_pi_bit_for_bit():
    params = dict(load_config("half_ev")["speed_pi"], feedforward="none", feedback="wheel")
    loop = SpeedLoop(params, 1e-3, 0.28)
    plain = PIController(params["kp"], params["ki"], -120.0, 120.0, 1e-3)
    rng = np.random.default_rng(3)
    for _ in range(300):
        v_ref, w = rng.uniform(15.0, 25.0), rng.uniform(50.0, 90.0)
        assert loop.update(v_ref, w, 0.0) == pi_step(plain.state, plain.p, v_ref / 0.28 - w)


def test_speed_loop_feedforward_on_a_ramp():
    params = dict(load_config("half_ev")["speed_pi"], feedback="vehicle", feedforward_gain=50.0,
                  kp=0.0, ki=0.0)
    loop = SpeedLoop(params, 1e-3, 0.28)
    slope = 0.7   # m/s^2
    outs = [loop.update(16.0 + slope * k * 1e-3, 0.0, 16.0 + slope * k * 1e-3)
            for k in range(20)]
    assert outs[0] == 0.0                       # no previous reference yet
    assert outs[-1] == pytest.approx(50.0 * slope, rel=1e-9)   # no lag with vehicle feedback


def test_phase_currents_at_a_commutation():
    """First sample of a sector: the old pair still conducts; A incoming high (sector 1)."""
    code, ia, ib, ic = 0b100, 0.0, -20.0, 20.0   # from sector 6 (C high, B low)
    assert pair_current(code, ia, ib, ic) == 10.0
    assert torque_current(code, ia, ib, ic) == 20.0      # C still on its +1 flat top
    assert incoming_current(code, ia, ib, ic) == 0.0     # A has not started
    code, ia, ib, ic = 0b100, 20.0, -20.0, 0.0           # transfer done: all agree
    assert pair_current(code, ia, ib, ic) == torque_current(code, ia, ib, ic) == \
        incoming_current(code, ia, ib, ic) == 20.0


def test_torque_current_follows_the_torque_through_commutation():
    cfg = load_config("half_ev", {"current_pi": {"measurement": "torque"}})
    loop = runner._Loop(cfg, Scenario.load("paper_2022"))
    loop.set_environment(0.0)
    y, p, env = loop.plant.y, loop.plant.p, loop.plant.env
    kt = cfg["plant"]["emf_constant"]
    aux = np.zeros(len(loop.plant.aux))
    gates = np.zeros(6)
    code_before, seen = K.sensor_hall(y, p), 0
    for k in range(400):
        code = K.sensor_hall(y, p)
        ia, ib, ic = y[K.Y_IA], y[K.Y_IB], y[K.Y_IC]
        if code != code_before:   # the first sample of a sector: the old pair still conducts
            K.evaluate(y, p, env, aux)
            torque_i = aux[AUX_MOTOR_TORQUE] / (2.0 * kt)
            # the sample lags the edge by 0..1 tick (0.07 rad electrical at 60 km/h), over
            # which the shape functions leave their flat tops: 0 to 7.3 % seen, in
            # proportion to the lag, whatever the start state
            assert torque_current(code, ia, ib, ic) == pytest.approx(torque_i, rel=0.08)
            assert pair_current(code, ia, ib, ic) < 0.6 * torque_i
            seen += 1
        code_before = code
        u = loop.cpi.update(loop.i0 - torque_current(code, ia, ib, ic))
        decode_gates(code, u, gates)
        K.advance(y, p, env, gates, k * 1e-4, 1e-4)
    assert seen >= 2


@pytest.mark.graph
def test_graph_equals_offline_with_feedforward_wheel_feedback_and_torque_current(
        tmp_path, rclpy_context):
    """The paths off the default (the default graph: test/graph/test_graph.py)."""
    from halfev_ros.graph.inprocess import InProcessGraph
    from halfev_ros.graph.params import node_parameters, recorder_parameters
    overrides = {"speed_pi": {"feedback": "wheel"}, "current_pi": {"measurement": "torque"}}
    sc = Scenario.load("short_test")
    cfg = load_config(sc.vehicle, overrides)
    duration = 0.55   # into the ramp, so the feedforward acts
    out = str(tmp_path / "bag")
    graph = InProcessGraph([("/", node_parameters(cfg, sc, duration=duration, record=True))],
                           [("/", recorder_parameters(cfg, sc, out))], context=rclpy_context)
    try:
        failed = graph.spin(wall_limit=240)
        assert not failed, [n.failure for n in failed]
    finally:
        graph.shutdown()
    res = runner.run(cfg, sc, duration=duration)
    assert np.abs(np.diff(res.speed_ref[-40:])).max() > 0   # the ramp is on
    for name, ref in (("current_ref", res.current_ref), ("duty", res.duty),
                      ("plant_state", res.published_state), ("phase_currents", res.currents)):
        got = bag.read_arrays(out, "/" + name).data
        assert got.shape == ref.shape and np.array_equal(got, ref), name
