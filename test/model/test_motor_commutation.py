# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Back-EMF shape F, Hall sensors and the six-step commutation law (docs/model.md sec. 1-2).

Expectations are written out here from docs/model.md: the trapezoid as a
piecewise-linear interpolation through its corners, the Hall/commutation
table as literal rows, and the torque of each sector from the currents that
the decoded line voltage drives.
"""

import math

import numpy as np
import pytest

from halfev_ros.config.params import load_config
from halfev_ros.model.control import commutation as C
from halfev_ros.model.plant import layout as L
from halfev_ros.model.plant import motor as M
from halfev_ros.model.plant.system import Plant

TWO_PI = 2.0 * math.pi
DEG = math.pi / 180.0

# docs/model.md sec. 2 table: sector -> (Hall code, high phase, low phase); phases a=0, b=1, c=2.
TABLE = {
    1: (0b100, 0, 1),
    2: (0b110, 0, 2),
    3: (0b010, 1, 2),
    4: (0b011, 1, 0),
    5: (0b001, 2, 0),
    6: (0b101, 2, 1),
}

# Float rounding of theta at an exact edge (k*pi/3) may land on either side;
# 1e-9 rad is far above that rounding and far below any physical resolution.
EDGE_EPS = 1e-9


def f_expected(theta):
    """The unit trapezoid of docs/model.md sec. 1 through its corners (independent of the code)."""
    x = np.mod(theta, TWO_PI)
    return np.interp(x, [0.0, 2 * math.pi / 3, math.pi, 5 * math.pi / 3, TWO_PI],
                     [1.0, 1.0, -1.0, -1.0, 1.0])


# --- F ---------------------------------------------------------------------------

@pytest.mark.parametrize("theta, value", [
    (0.0, 1.0),                      # start of the +1 flat top
    (120 * DEG - EDGE_EPS, 1.0),     # end of the +1 flat top
    (120 * DEG, 1.0),                # falling flank starts at 1
    (150 * DEG, 0.0),                # middle of the falling flank
    (135 * DEG, 0.5),                # quarter of the flank: 1 - 2*(15/60)
    (180 * DEG, -1.0),               # -1 flat top starts
    (240 * DEG, -1.0),
    (300 * DEG - EDGE_EPS, -1.0),
    (330 * DEG, 0.0),                # middle of the rising flank
    (345 * DEG, 0.5),
    (360 * DEG, 1.0),                # periodic
    (-30 * DEG, 0.0),                # = 330 deg
    (720 * DEG + 150 * DEG, 0.0),    # two periods on
])
def test_trapezoid_values_at_edges_and_flanks(theta, value):
    # Flanks are linear with slope 2 per 60 degrees; 1e-7 covers the 1e-9 rad edge offsets
    # (slope 6/pi per rad) and float rounding.
    assert M.trapezoid(theta) == pytest.approx(value, abs=1e-7)


def test_trapezoid_matches_piecewise_linear_shape_everywhere():
    theta = np.linspace(-TWO_PI, 3 * TWO_PI, 40001)
    got = np.array([M.trapezoid(t) for t in theta])
    # Only float rounding separates the two piecewise-linear evaluations.
    np.testing.assert_allclose(got, f_expected(theta), atol=1e-12)


def test_three_phase_shapes_are_shifted_by_120_degrees():
    # The kernel evaluates the three phases together (phase_shapes); they must be
    # F(theta), F(theta - 120 deg), F(theta - 240 deg) at every angle, including the wraps.
    theta = np.linspace(-TWO_PI, 3 * TWO_PI, 12001)
    out = np.zeros(3)
    for t in theta:
        expected = [f_expected(t - k * 2 * math.pi / 3) for k in range(3)]
        np.testing.assert_allclose(M.phase_shapes(t), expected, atol=1e-12)
        M.shape_functions(t, out)
        np.testing.assert_allclose(out, expected, atol=1e-12)


def test_trapezoid_flat_tops_are_120_degrees():
    # Uniform grid of one period: the fraction of samples on each flat top is its width / 360.
    theta = (np.arange(360000) + 0.5) * TWO_PI / 360000
    f = np.array([M.trapezoid(t) for t in theta])
    assert np.mean(f == 1.0) == pytest.approx(120 / 360, abs=1e-5)
    assert np.mean(f == -1.0) == pytest.approx(120 / 360, abs=1e-5)
    # Flanks: 60 degrees each, linear: the slope is -2/(pi/3) and +2/(pi/3) [1/rad].
    fall = (theta > 121 * DEG) & (theta < 179 * DEG)
    rise = (theta > 301 * DEG) & (theta < 359 * DEG)
    np.testing.assert_allclose(np.diff(f[fall]) / np.diff(theta[fall]), -6 / math.pi, rtol=1e-6)
    np.testing.assert_allclose(np.diff(f[rise]) / np.diff(theta[rise]), 6 / math.pi, rtol=1e-6)


def test_motor_back_emf_and_torque_at_standstill():
    motor = M.BLDCMotor(0.1, 0.3e-3, 1.3, 12)
    # theta_e = 30 deg: Fa = 1, Fb = -1, Fc = F(-210) = F(150) = 0
    theta_m = (30 * DEG) / 12
    np.testing.assert_allclose(motor.back_emf(theta_m, 10.0), [13.0, -13.0, 0.0], atol=1e-12)
    # Te = Kt*(1*20 + (-1)*(-20) + 0*0) = 1.3*40 = 52 N m, finite at w = 0
    assert motor.torque(theta_m, [20.0, -20.0, 0.0]) == pytest.approx(52.0, rel=1e-12)


def test_motor_rhs_keeps_current_sum_constant():
    motor = M.BLDCMotor(0.1, 0.3e-3, 1.3, 12)
    di = motor.rhs([5.0, -2.0, -3.0], [300.0, 0.0, 150.0], 0.123, 40.0)
    # The star point v_n is chosen so that sum(di/dt) = 0 (sum of currents stays 0).
    assert abs(di.sum()) < 1e-6 * np.abs(di).max()


# --- Hall sensors ------------------------------------------------------------------

def test_hall_sequence_over_the_six_sectors():
    got = [C.hall_code((60 * s + 30) * DEG, 0.0) for s in range(6)]
    assert got == [0b100, 0b110, 0b010, 0b011, 0b001, 0b101]
    assert got == [TABLE[s + 1][0] for s in range(6)]


def test_hall_code_changes_exactly_at_sector_edges():
    for s in range(6):
        edge = 60 * s * DEG
        before = TABLE[(s - 1) % 6 + 1][0]
        after = TABLE[s + 1][0]
        assert C.hall_code(edge - EDGE_EPS, 0.0) == before, f"just below {60 * s} deg"
        assert C.hall_code(edge + EDGE_EPS, 0.0) == after, f"just above {60 * s} deg"


def test_hall_codes_are_gray_and_each_bit_is_high_for_180_degrees():
    codes = [TABLE[s][0] for s in range(1, 7)]
    for a, b in zip(codes, codes[1:] + codes[:1], strict=False):
        assert bin(a ^ b).count("1") == 1, f"{a:03b} -> {b:03b} changes more than one bit"
    theta = (np.arange(3600) + 0.5) * TWO_PI / 3600
    bits = np.array([[(C.hall_code(t, 0.0) >> (2 - j)) & 1 for j in range(3)] for t in theta])
    np.testing.assert_allclose(bits.mean(axis=0), 0.5, atol=1e-12)
    assert C.hall_code(1.0, 0.0) not in (0b000, 0b111)


@pytest.mark.parametrize("offset_deg", [60.0, -60.0, 20.0, -175.0])
def test_hall_offset_shifts_the_sequence(offset_deg):
    off = offset_deg * DEG
    for theta_deg in np.arange(0.5, 720.0, 7.0):
        # The sensors see theta_e + offset: the code of the angle shifted by the offset.
        shifted = (theta_deg + offset_deg) % 360.0
        sector = int(shifted // 60) + 1
        assert C.hall_code(theta_deg * DEG, off) == TABLE[sector][0], f"theta_e {theta_deg} deg"


def test_hall_bits_pack_and_unpack():
    out = np.zeros(3, dtype=np.int64)
    for code in range(8):
        C.hall_bits(code, out)
        assert list(out) == [(code >> 2) & 1, (code >> 1) & 1, code & 1]
        assert C.hall_from_bits(*out) == code


# --- decoder ------------------------------------------------------------------------

def gates_of(code, u):
    g = np.zeros(6)
    C.decode_gates(code, u, g)
    return g


def test_commutation_table_drives_flat_tops():
    for sector, (code, high, low) in TABLE.items():
        assert (C.HIGH_PHASE[code], C.LOW_PHASE[code]) == (high, low), f"sector {sector}"
        # Over the whole sector the high phase sits on its +1 flat top, the low phase on -1.
        for theta_deg in np.linspace(60 * (sector - 1) + 1e-6, 60 * sector - 1e-6, 25):
            f = f_expected(np.array([theta_deg * DEG - k * 2 * math.pi / 3 for k in range(3)]))
            assert f[high] == 1.0 and f[low] == -1.0


@pytest.mark.parametrize("u", [-1.0, -0.37, 0.0, 0.25, 1.0])
def test_decode_gates_duties_and_line_voltage(u):
    vdc = 300.0
    for code, high, low in TABLE.values():
        g = gates_of(code, u)
        off = 3 - high - low
        assert np.all((g >= 0.0) & (g <= 1.0))
        # Complementary PWM on the two conducting legs, third leg fully off.
        assert g[high] + g[3 + high] == pytest.approx(1.0, abs=1e-15)
        assert g[low] + g[3 + low] == pytest.approx(1.0, abs=1e-15)
        assert g[off] == 0.0 and g[3 + off] == 0.0
        # Averaged leg voltage = upper duty * Vdc: the pair sees u*Vdc.
        assert (g[high] - g[low]) * vdc == pytest.approx(u * vdc, abs=1e-12)
        assert g[high] == pytest.approx(0.5 * (1 + u), abs=1e-15)


def test_decode_gates_clips_the_command():
    np.testing.assert_array_equal(gates_of(0b100, 1.7), gates_of(0b100, 1.0))
    np.testing.assert_array_equal(gates_of(0b011, -3.0), gates_of(0b011, -1.0))


@pytest.mark.parametrize("code", [0b000, 0b111, -1, 8])
def test_invalid_codes_switch_everything_off(code):
    np.testing.assert_array_equal(gates_of(code, 0.8), np.zeros(6))
    assert C.pair_current(code, 10.0, -4.0, -6.0) == 0.0


def test_pair_current_per_sector():
    ia, ib, ic = 10.0, -8.0, -2.0
    # (i_high - i_low)/2 from the table, by hand
    expected = {0b100: (10 + 8) / 2, 0b110: (10 + 2) / 2, 0b010: (-8 + 2) / 2,
                0b011: (-8 - 10) / 2, 0b001: (-2 - 10) / 2, 0b101: (-2 + 8) / 2}
    for code, value in expected.items():
        assert C.pair_current(code, ia, ib, ic) == pytest.approx(value, abs=1e-15)


@pytest.mark.parametrize("u", [0.6, 0.05, -0.05, -0.6])
def test_decoded_voltage_gives_torque_of_the_command_sign_in_every_sector(u):
    """Currents the decoded averaged leg voltages drive at standstill, then Te from F."""
    rs, kt, vdc = 0.1, 1.3, 300.0
    for sector, (code, _high, _low) in TABLE.items():
        g = gates_of(code, u)
        # Conducting legs: those with a switch on. Their average terminal voltages are
        # upper duty * Vdc; at standstill (no EMF) the steady current through the two
        # series phases is (v_1 - v_2)/(2 Rs), into the leg with the higher voltage.
        legs = [k for k in range(3) if g[k] + g[3 + k] > 0.0]
        assert len(legs) == 2
        k1, k2 = legs
        i_pair = (g[k1] - g[k2]) * vdc / (2 * rs)
        i = np.zeros(3)
        i[k1], i[k2] = i_pair, -i_pair
        theta = np.linspace(60 * (sector - 1), 60 * sector, 121)[1:-1] * DEG
        te = [kt * sum(f_expected(t - k * 2 * math.pi / 3) * i[k] for k in range(3))
              for t in theta]
        mean_te = float(np.mean(te))
        # Flat tops: |Te| = 2*Kt*|I| = 2*1.3*|u|*300/0.2 exactly
        assert mean_te == pytest.approx(2 * kt * u * vdc / (2 * rs), rel=1e-9), f"sector {sector}"


@pytest.fixture(scope="module")
def bench():
    """Motor on a bench with a huge inertia: the speed stays put while the current builds."""
    cfg = load_config("half_ev",
                      {"plant": {"vehicle_layout": "motor_bench", "wheel_inertia": 1e6}})
    return cfg["plant"]


@pytest.mark.parametrize("u", [0.3, -0.3])
def test_plant_mean_torque_sign_in_every_sector_at_low_speed(bench, u):
    # 2 rad/s (line EMF 5.2 V << |u|*Vdc = 90 V): in 20 ms the rotor turns 0.04 rad mech = 27 deg
    # electrical, so starting 10 deg into a sector it stays on the sector's table row.
    for sector, (code, _high, _low) in TABLE.items():
        plant = Plant(bench)
        plant.y[L.Y_THETA] = ((60 * (sector - 1) + 10) * DEG) / bench["pole_pairs"]
        plant.y[L.Y_W] = 2.0
        assert plant.hall_code() == code
        gates = np.zeros(6)
        torques = []
        for _ in range(200):  # 20 ms = 6.7 electrical time constants Lc/Rs
            C.decode_gates(plant.hall_code(), u, gates)
            plant.tick(gates)
            y = plant.y
            th = bench["pole_pairs"] * y[L.Y_THETA]
            torques.append(1.3 * sum(f_expected(th - k * 2 * math.pi / 3) * y[k]
                                     for k in range(3)))
        assert plant.hall_code() == code, "rotor left the sector; test set-up wrong"
        assert np.sign(np.mean(torques)) == np.sign(u), f"sector {sector}"
        assert abs(y[0] + y[1] + y[2]) < 1e-9


@pytest.mark.parametrize("code", [0b000, 0b111])
def test_invalid_code_gives_zero_current_and_torque_in_the_plant(bench, code):
    plant = Plant(bench)
    plant.y[L.Y_W] = 20.0     # line EMF 52 V < Vdc: no diode conducts
    gates = np.zeros(6)
    for _ in range(50):
        C.decode_gates(code, 0.9, gates)
        plant.tick(gates)
    np.testing.assert_array_equal(plant.y[0:3], np.zeros(3))
    assert plant.y[L.E_DC] == 0.0
