# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Plant kernel physics: steady-state torque balance, averaged vs switching
inverter, the motor switched off at speed, the inverter's conduction rules and
DC-link current, the plant_state labels, and determinism.

Mean torques are computed from exact integrals rather than from samples:
the samples of the offline runner fall on the current-loop grid, where the
commutations also happen, so their mean is biased by the commutation
transients (about +0.8 % at 60 km/h). Two exact means are used:

* on the motor bench with a huge inertia, ``J*dw/dt = Te - B*w`` integrates to
  ``mean Te = (J*(w1 - w0) + B*(theta1 - theta0))/T``;
* on the car, the mechanical power ``Te*w`` is the DC energy minus copper
  losses minus the change of magnetic energy, and ``w`` is constant within
  1e-4 after settling, so ``mean Te = (E_dc - E_cu - dE_mag)/(theta1 - theta0)``.
"""

import math

import numpy as np
import pytest

from halfev_ros import contract
from halfev_ros.config.params import load_config
from halfev_ros.config.scenario import Scenario
from halfev_ros.model.control.commutation import decode_gates
from halfev_ros.model.control.pi import current_controller
from halfev_ros.model.offline import CurrentRecord, PiArrays, plant_arrays, run_current_ticks
from halfev_ros.model.plant import kernel as K
from halfev_ros.model.plant import layout as L
from halfev_ros.model.plant.inverter import conduction
from halfev_ros.model.plant.system import Plant
from halfev_ros.sim import runner as sim

# Reference car and motor, docs/model.md sec. 6
M, G, LF, LR, H = 600.0, 9.81, 1.0, 1.2, 0.55
RHO, CX, CZ, S = 1.225, 0.35, 0.10, 1.8
MU_RR, R, B = 0.012, 0.28, 0.01
RS, LC, KE, P, VDC = 0.1, 0.3e-3, 1.3, 12, 300.0
KMH = 1 / 3.6


def magnetic_energy(y):
    """0.5*Lc*sum(i^2) [J]: stored energy of a star winding with sum(i) = 0 and Lc = L - M."""
    return 0.5 * LC * float(np.sum(y[0:3] ** 2))


# --- steady state: motor torque = road load ------------------------------------------------

def hold_scenario(speed_kmh, road, slope_deg, wind_kmh, duration):
    return Scenario({"scenario": {"name": "hold", "initial": {"speed_kmh": speed_kmh},
                                  "road": road, "slope_deg": slope_deg, "wind_kmh": wind_kmh,
                                  "segments": [{"duration": duration, "hold_kmh": speed_kmh}]}})


# The initial state puts the vehicle at the reference speed with the wheel slipping ahead; the
# speed loop then brings the wheel (not the vehicle) to the reference, a transient with the speed
# loop's time constant (about 0.6 s). 3 s leaves it at about 2e-4 of the torque.
SETTLE = 3.0


@pytest.mark.parametrize("speed_kmh, road, slope_deg, wind_kmh", [
    (60.0, "dry", 0.0, 10.0),
    (80.0, "wet", 3.0, 0.0),
])
def test_steady_state_mean_torque_equals_road_load(speed_kmh, road, slope_deg, wind_kmh):
    cfg = load_config("half_ev")
    sc = hold_scenario(speed_kmh, road, slope_deg, wind_kmh, SETTLE + 1.5)
    first = sim.run(cfg, sc, duration=SETTLE, record_current=False)
    y0 = first.y_final
    # Window: a whole number of electrical periods (rounded to the 1 ms speed tick; the
    # 0.5 ms remainder weighs at most 0.5e-3*ripple/T < 1e-4 of the mean).
    f_el = P * y0[L.Y_W] / (2 * math.pi)
    n_periods = int(f_el * 1.0)
    window = round(n_periods / f_el, 3)
    y1 = sim.run(cfg, sc, duration=SETTLE + window, record_current=False).y_final
    d = lambda i: y1[i] - y0[i]  # noqa: E731 - a short difference helper
    mech_energy = d(L.E_DC) - d(L.E_COPPER) - (magnetic_energy(y1) - magnetic_energy(y0))
    torque = mech_energy / d(L.Y_THETA)
    # Road load torque at the mean speeds, written out from docs/model.md sec. 3-4: the front
    # rolling torque mu_rr*Fvf*r and the rear rolling force mu_rr*Fvr add up to
    # r*mu_rr*(M g cos - lift) whatever the load transfer.
    v = d(L.Y_X) / window
    w = d(L.Y_THETA) / window
    vr = v + wind_kmh * KMH
    drag = 0.5 * RHO * CX * S * vr * vr
    lift = 0.5 * RHO * CZ * S * vr * vr
    slope = math.radians(slope_deg)
    road_load = (R * (drag + M * G * math.sin(slope) + MU_RR * (M * G * math.cos(slope) - lift))
                 + B * w)
    # Settled: the inertial torque over the window is below 0.1 % of the load (measured 2e-4),
    # small against the 0.5 % tolerance of the balance.
    assert abs(R * M * d(L.Y_V) / window) < 1e-3 * road_load
    assert torque == pytest.approx(road_load, rel=0.005)
    # The mean vehicle speed is the reference less the slip (the loop holds the wheel speed).
    assert v == pytest.approx(speed_kmh * KMH, rel=0.01)


# --- averaged vs switching inverter ------------------------------------------------------

J_BENCH = 1e6  # kg m^2: the speed changes by < 1e-5 rad/s over the windows below


def bench(mode):
    cfg = load_config("half_ev", {"plant": {"vehicle_layout": "motor_bench",
                                            "wheel_inertia": J_BENCH, "inverter_mode": mode}})
    return cfg


def electrical_ticks(plant, w):
    """Current-loop ticks in one electrical period at ``w`` (chosen to be a whole number)."""
    period = 2 * math.pi / (P * w)
    n = int(round(period / plant.dt))
    assert abs(n * plant.dt - period) < 1e-12 * period, \
        "pick w with a whole number of ticks per period"
    return n


def bench_mean_torque(y0, y1, duration):
    return (J_BENCH * (y1[L.Y_W] - y0[L.Y_W]) + B * (y1[L.Y_THETA] - y0[L.Y_THETA])) / duration


def bench_energy_residual(y0, y1):
    """DC energy minus (stored rotor and magnetic energy + copper + viscous) over the window
    [J]."""
    d = lambda i: y1[i] - y0[i]  # noqa: E731
    stored = (0.5 * J_BENCH * (y1[L.Y_W] ** 2 - y0[L.Y_W] ** 2)
              + magnetic_energy(y1) - magnetic_energy(y0))
    return d(L.E_DC) - stored - d(L.E_COPPER) - d(L.E_VISCOUS)


def run_closed_current_loop(mode, w, i_ref, settle_periods=3, periods=2):
    """Bench at speed ``w`` with the current PI holding ``i_ref``; returns (mean Te, y0, y1)."""
    cfg = bench(mode)
    plant = Plant(cfg["plant"])
    plant.y[L.Y_W] = w
    n = electrical_ticks(plant, w)
    cpi = current_controller(cfg["current_pi"], plant.dt)
    cpi.reset((2 * RS * i_ref + 2 * KE * w) / VDC)   # start near the steady command
    rec_i = np.zeros(1, dtype=np.int64)
    rec = CurrentRecord(rec_i, np.zeros((1, 3)), np.zeros(1), np.zeros((1, 6)), False)
    pi = PiArrays(cpi.state, cpi.p)
    run_current_ticks(plant_arrays(plant), pi, i_ref, 0, settle_periods * n, plant.period_ns,
                      rec, 0)
    y0 = plant.y.copy()
    run_current_ticks(plant_arrays(plant), pi, i_ref, settle_periods * n, periods * n,
                      plant.period_ns, rec, 0)
    return bench_mean_torque(y0, plant.y, periods * n * plant.dt), y0, plant.y.copy()


def run_fixed_command(mode, w, u, settle_periods=2, periods=2):
    """Bench at speed ``w`` with a fixed command ``u`` decoded from the Hall sensors."""
    plant = Plant(bench(mode)["plant"])
    plant.y[L.Y_W] = w
    n = electrical_ticks(plant, w)
    gates = np.zeros(6)
    for _ in range(settle_periods * n):
        decode_gates(plant.hall_code(), u, gates)
        plant.tick(gates)
    y0 = plant.y.copy()
    for _ in range(periods * n):
        decode_gates(plant.hall_code(), u, gates)
        plant.tick(gates)
    return bench_mean_torque(y0, plant.y, periods * n * plant.dt), y0, plant.y.copy()


def w_for_period(seconds):
    return 2 * math.pi / (P * seconds)


@pytest.mark.parametrize("w, i_ref", [
    (w_for_period(0.040), 100.0),    # 13 rad/s, high current
    (w_for_period(0.010), 23.0),     # 52 rad/s: about the 60 km/h cruise
    (w_for_period(0.0075), 60.0),    # 70 rad/s, accelerating
    (w_for_period(0.010), -40.0),    # regenerative braking
])
def test_switching_inverter_mean_torque_matches_averaged_in_closed_current_loop(w, i_ref):
    te_avg, y0a, y1a = run_closed_current_loop("averaged", w, i_ref)
    te_sw, y0s, y1s = run_closed_current_loop("switching", w, i_ref)
    # Independent order of magnitude: on the flat tops Te = 2*Kt*I (commutation dips aside).
    assert te_avg == pytest.approx(2 * KE * i_ref, rel=0.1)
    # docs/model.md: the switching inverter must agree with the averaged one in the mean (2 %).
    assert te_sw == pytest.approx(te_avg, rel=0.02)
    # Energy is conserved by both inverters: residual below 1e-5 of the DC energy (RK4 error).
    for y0, y1 in ((y0a, y1a), (y0s, y1s)):
        assert abs(bench_energy_residual(y0, y1)) < 1e-5 * abs(y1[L.E_DC] - y0[L.E_DC])


def test_switching_inverter_mean_torque_matches_averaged_at_fixed_command_low_speed():
    # 13 rad/s, u = 0.2: 60 V against a 34 V line EMF; the operating point is well conditioned
    # (the net 26 V is large against any difference of the mean voltage).
    w = w_for_period(0.040)
    te_avg = run_fixed_command("averaged", w, 0.2)[0]
    te_sw = run_fixed_command("switching", w, 0.2)[0]
    # Flat-top bound: steady pair current (u*Vdc - 2*Ke*w)/(2*Rs) = (60 - 34.03)/0.2 = 129.8 A,
    # Te = 2*Kt*I = 337.6 N m. Without a current loop each new pair's current rises with
    # 2Lc/(2Rs) = 3 ms in a 6.7 ms sector, so the mean lies well below it, but above 60 %.
    flat_top = 2 * KE * (0.2 * VDC - 2 * KE * w) / (2 * RS)
    assert 0.6 * flat_top < te_avg < flat_top
    assert te_sw == pytest.approx(te_avg, rel=0.02)


@pytest.mark.xfail(strict=True, reason="at a fixed command near the back-EMF the switching "
                   "inverter gives 3.8 % less torque than the averaged one: during the zero "
                   "vectors (both conducting legs at the same rail) the floating phase's terminal "
                   "leaves the rails and its diode conducts, which the averaged leg voltages "
                   "never produce")
def test_switching_inverter_mean_torque_matches_averaged_at_fixed_command_cruise_speed():
    # 52 rad/s, u chosen for a net 10 V over the pair (about 50 A): a realistic cruise point.
    w = w_for_period(0.010)
    u = (2 * KE * w + 10.0) / VDC
    te_avg = run_fixed_command("averaged", w, u)[0]
    te_sw = run_fixed_command("switching", w, u)[0]
    assert te_sw == pytest.approx(te_avg, rel=0.02)


# --- motor switched off at speed -----------------------------------------------------------

def test_all_switches_off_above_the_bus_voltage_rectifies_into_the_bus():
    plant = Plant(bench("averaged")["plant"])
    w = 150.0                     # line EMF peak 2*Ke*w = 390 V > Vdc = 300 V
    plant.y[L.Y_W] = w
    gates = np.zeros(6)
    for _ in range(100):          # 10 ms, 3.4 electrical periods
        plant.tick(gates)
    # Through the six diodes the 90 V excess drives current into the bus, braking the rotor.
    assert plant.y[L.E_DC] < -1.0
    assert plant.y[L.Y_W] < w


def test_all_switches_off_below_the_bus_voltage_carries_no_current():
    plant = Plant(bench("averaged")["plant"])
    plant.y[L.Y_W] = 100.0        # line EMF peak 260 V < 300 V: the diodes stay blocked
    gates = np.zeros(6)
    for _ in range(100):
        plant.tick(gates)
    np.testing.assert_array_equal(plant.y[0:3], np.zeros(3))
    assert plant.y[L.E_DC] == 0.0


def test_dc_link_current_counts_the_current_freewheeling_through_an_upper_diode():
    """i_dc = sum_k a_k*i_k (docs/model.md sec. 2): a negative phase current in a leg whose
    switches are off part of the period returns to the bus through the upper diode."""
    plant = Plant(bench("averaged")["plant"])
    plant.y[L.Y_IA] = -10.0       # leg a: upper switch 30 %, then its upper diode conducts
    plant.y[L.Y_IB] = 10.0        # leg b: lower switch 50 %, then its lower diode conducts
    s_a, s_b_low = 0.3, 0.5       # at standstill (no back-EMF) phase c floats at 150 V
    gates = np.array([s_a, 0.0, 0.0, 0.0, s_b_low, 0.0])
    dt = 1e-8                     # currents move by about 5 mA: the rate is the initial one
    K.advance(plant.y, plant.p, plant.env, gates, 0.0, dt)
    upper_switch_only = VDC * s_a * -10.0                  # -900 W
    with_upper_diode = VDC * (s_a + (1.0 - s_a)) * -10.0   # -3000 W
    assert plant.y[L.E_DC] / dt == pytest.approx(with_upper_diode, rel=1e-3)
    assert abs(plant.y[L.E_DC] / dt - upper_switch_only) > 2000.0
    assert plant.y[L.Y_IC] == 0.0


@pytest.mark.parametrize("up, lo, current, expected_a, connected", [
    (0.6, 0.4, 5.0, 0.6, True),       # fully switched leg: the upper switch's duty
    (0.3, 0.2, 5.0, 0.3, True),       # off half the time, i > 0: the lower diode, 0 V
    (0.3, 0.2, -5.0, 0.8, True),      # off half the time, i < 0: the upper diode, Vdc
    (0.3, 0.2, 0.0, 0.6, True),       # no current, switching: the switches share the time
    (0.0, 0.0, 0.0, 0.0, False),      # open and no current: the phase floats
    (0.7, 0.5, 5.0, 0.0, True),       # shoot-through refused: opened, the lower diode carries i
])
def test_leg_upper_conduction_fraction(up, lo, current, expected_a, connected):
    """a_k of docs/model.md sec. 2 on leg a, with legs b and c fully switched (so the
    diode-onset rules for floating phases do not apply)."""
    p = Plant(bench("averaged")["plant"]).p
    y = np.zeros(L.NY)
    y[L.Y_IA] = current
    ups = np.array([up, 1.0, 0.0])
    los = np.array([lo, 0.0, 1.0])
    a = np.empty(3)
    conn = np.zeros(3, dtype=np.bool_)
    n = conduction(y, p, ups, los, VDC, 0.0, 0.0, a, conn)
    assert bool(conn[0]) is connected and n == 2 + connected
    assert a[0] == pytest.approx(expected_a, abs=1e-15)
    assert (a[1], a[2]) == (1.0, 0.0)


def test_plant_state_labels_name_the_values_evaluate_fills():
    """The label list lives in the model (layout.PLANT_STATE, re-exported by the contract) and
    names what ``evaluate`` writes: checked on values that can be told apart."""
    assert contract.PLANT_STATE is L.PLANT_STATE
    cfg = load_config("half_ev")
    plant = Plant(cfg["plant"])
    plant.set_environment("wet", math.radians(2.0), 3.0)
    plant.y[L.Y_THETA] = 0.01
    plant.y[L.Y_W] = 70.0
    plant.y[L.Y_V] = 19.0
    plant.y[L.Y_X] = 123.0
    get = dict(zip(plant.state_labels, plant.state_values(), strict=False))
    assert (get["wheel_speed"], get["vehicle_speed"], get["position"]) == (70.0, 19.0, 123.0)
    assert (get["slope"], get["wind_speed"]) == (math.radians(2.0), 3.0)
    assert get["emf_ab"] == get["emf_a"] - get["emf_b"]
    assert get["slip"] == pytest.approx((70.0 * R - 19.0) / (70.0 * R), rel=1e-12)
    assert get["road_peak_mu"] == pytest.approx(0.88, abs=0.01)
    assert get["drag_force"] == pytest.approx(0.5 * RHO * CX * S * 22.0 ** 2, rel=1e-12)


# --- determinism ----------------------------------------------------------------------------

def test_two_runs_are_bit_identical():
    cfg = load_config("half_ev")
    sc = Scenario.load("short_test")
    a = sim.run(cfg, sc)
    b = sim.run(cfg, sc)
    for name in ("t", "state", "speed_ref", "current_ref", "y_final", "hall", "currents", "duty",
                 "gates"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert a.energy == b.energy
    # not trivially equal: the run moved and commutated
    assert len(np.unique(a.hall)) == 6
    assert a.y_final[L.Y_X] > 20.0
