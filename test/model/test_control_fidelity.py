# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Speed feedforward, speed feedback choice and the current measurement (issue 15).

The targets are checked on the offline runner's arrays of paper_2022 with formulas
written here (overshoot, settling, steady-state error), against the plain PI; the
lockstep graph must equal the offline runner with the new paths on.
"""

import numpy as np
import pytest

from halfev_ros.config.params import load_config
from halfev_ros.config.scenario import Scenario
from halfev_ros.io import bag
from halfev_ros.model.control.commutation import (decode_gates, incoming_current, pair_current,
                                                  torque_current)
from halfev_ros.model.control.pi import PIController, pi_step
from halfev_ros.model.control.speed import SpeedLoop, ramp_feedforward_gain
from halfev_ros.model.plant import kernel as K
from halfev_ros.model.plant.layout import AUX_MOTOR_TORQUE
from halfev_ros.sim import runner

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


def _after_ramps(res):
    """[(segment name, sign, wheel-speed error after the ramp [km/h], its times [s])]."""
    r = res.config["plant"]["wheel_radius"]
    err = (res.column("wheel_speed") * r - res.speed_ref) * KMH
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


def test_default_feedforward_has_no_overshoot_and_settles_fast(default_run, plain_pi_run):
    ramps = _after_ramps(default_run)
    assert len(ramps) == 5
    for name, sign, err, t in ramps:
        over, settle = _overshoot_and_settling(sign, err, t)
        assert over < 0.05, (name, over)
        assert settle < 0.3, (name, settle)
    # the plain PI (today's behaviour, still selectable) overshoots every ramp
    for name, sign, err, t in _after_ramps(plain_pi_run):
        assert _overshoot_and_settling(sign, err, t)[0] > 0.15, name


def test_vehicle_feedback_removes_the_steady_state_vehicle_error(default_run):
    res = _paper({"speed_pi": {"feedback": "vehicle"}})
    for run, bound in ((res, 0.05), (default_run, None)):
        err = (run.column("vehicle_speed") - run.speed_ref) * KMH
        worst = max(abs(err[(run.t >= (i + 1) * SEGMENT - 2.0) & (run.t < (i + 1) * SEGMENT)]
                        .mean()) for i in range(len(run.scenario.segments)))
        if bound is not None:
            assert worst < bound
        else:   # wheel feedback holds r*w, so the vehicle runs the slip below
            assert worst > 0.2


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


def test_ramp_feedforward_gain_is_the_inertial_current():
    plant = load_config("half_ev")["plant"]
    r, kt = plant["wheel_radius"], plant["emf_constant"]
    accel = 0.5
    torque = plant["wheel_inertia"] * accel / r + r * plant["mass"] * accel   # N m
    assert ramp_feedforward_gain(plant) * accel == pytest.approx(torque / (2.0 * kt))


def test_speed_loop_without_feedforward_is_the_plain_pi_bit_for_bit():
    params = dict(load_config("half_ev")["speed_pi"], feedforward="none")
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
            assert torque_current(code, ia, ib, ic) == pytest.approx(torque_i, rel=0.06)
            assert pair_current(code, ia, ib, ic) < 0.6 * torque_i
            seen += 1
        code_before = code
        u = loop.cpi.update(loop.i0 - torque_current(code, ia, ib, ic))
        decode_gates(code, u, gates)
        K.advance(y, p, env, gates, k * 1e-4, 1e-4)
    assert seen >= 2


def test_graph_equals_offline_with_feedforward_vehicle_feedback_and_torque_current(
        tmp_path, rclpy_context):
    from halfev_ros.graph.inprocess import InProcessGraph
    from halfev_ros.graph.params import node_parameters, recorder_parameters
    overrides = {"speed_pi": {"feedback": "vehicle"}, "current_pi": {"measurement": "torque"}}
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
                      ("plant_state", res.state), ("phase_currents", res.currents)):
        got = bag.read_arrays(out, "/" + name).data
        assert got.shape == ref.shape and np.array_equal(got, ref), name
