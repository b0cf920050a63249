# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Slip ratio and Magic Formula tire force (docs/model.md sec. 3).

Force values are worked out by hand below (intermediate coefficients in the
comments); the peak of every road preset is found by a golden-section search
written here, on a Magic Formula written here, and where possible also in
closed form (the peak of D*sin(C*atan(x)) with C > 1 is D, reached where
C*atan(x) = pi/2).
"""

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from halfev_ros.model.plant import tire as T

# docs/model.md sec. 3, published '89 dry set and the road presets, written out again.
B89 = (1.65, -21.3, 1144.0, 49.6, 226.0, 0.069, -0.006, 0.056, 0.486)
PRESETS = {"dry": (10.0, 1.9, 1.0, 0.97), "wet": (12.0, 2.3, 0.82, 1.0),
           "snow": (5.0, 2.0, 0.3, 1.0), "ice": (4.0, 2.0, 0.1, 1.0)}
WET_RATIO = 0.82  # docs/model.md: the wet '89 set scales b1, b2 by the wet/dry peak ratio
ROAD_RATIO = {road: c[2] / 1.0 for road, c in PRESETS.items()}
FZ_FRONT = 600.0 * 9.81 * 1.2 / 2.2   # static front load of the reference car, 3210.5 N


def mf89(slip, fz, ratio=1.0):
    """Independent '89 formula: Fz in kN, slip in percent; b1, b2 scaled by ``ratio``."""
    b = list(B89)
    b[1] *= ratio
    b[2] *= ratio
    f = fz / 1000.0
    c = b[0]
    d = (b[1] * f + b[2]) * f
    bb = (b[3] * f * f + b[4] * f) * math.exp(-b[5] * f) / (c * d)
    e = b[6] * f * f + b[7] * f + b[8]
    x = bb * 100.0 * slip
    return d * math.sin(c * math.atan(x - e * (x - math.atan(x))))


def mf_bcde(slip, fz, road):
    b, c, d, e = PRESETS[road]
    x = b * slip
    return fz * d * math.sin(c * math.atan(x - e * (x - math.atan(x))))


def golden_max(fun, lo, hi, tol=1e-11):
    """Arg max of a unimodal ``fun`` on [lo, hi] by golden-section search."""
    r = (math.sqrt(5.0) - 1.0) / 2.0
    a, b = lo, hi
    x1, x2 = b - r * (b - a), a + r * (b - a)
    f1, f2 = fun(x1), fun(x2)
    while b - a > tol:
        if f1 < f2:
            a, x1, f1 = x1, x2, f2
            x2 = a + r * (b - a)
            f2 = fun(x2)
        else:
            b, x2, f2 = x2, x1, f1
            x1 = b - r * (b - a)
            f1 = fun(x1)
    x = 0.5 * (a + b)
    return x, fun(x)


def coarse_then_golden(fun, hi=1.0):
    """Bracket the global maximum on a grid, then refine (guards against a second hump)."""
    grid = np.linspace(1e-5, hi, 20001)
    vals = np.array([fun(s) for s in grid])
    i = int(np.argmax(vals))
    return golden_max(fun, grid[max(i - 1, 0)], grid[min(i + 1, grid.size - 1)])


# --- hand values -------------------------------------------------------------------

@pytest.mark.parametrize("fz, slip, expected", [
    # Fz = 2 kN: C = 1.65; D = (-21.3*2 + 1144)*2 = 2202.8 N;
    # B = (49.6*4 + 226*2)*exp(-0.138)/(1.65*2202.8) = 650.4*0.871099/3634.62 = 0.155879;
    # E = -0.006*4 + 0.056*2 + 0.486 = 0.574.
    # slip 10 %: Bk = 1.55879, atan = 1.00033, x = 1.55879 - 0.574*0.55846 = 1.23824,
    # atan(x) = 0.89110, sin(1.65*0.89110) = 0.995016 -> 2191.82 N
    (2000.0, 0.10, 2191.818111524742),
    (2000.0, -0.10, -2191.818111524742),    # odd in the slip
    # slip 5 %: Bk = 0.779397, x = 0.779397 - 0.574*(0.779397 - 0.662043) = 0.712035,
    # sin(1.65*atan(x)) = sin(1.65*0.618900) = 0.852602 -> 1878.13 N
    (2000.0, 0.05, 1878.125181337808),
    # Fz = 3.2 kN: D = (-21.3*3.2 + 1144)*3.2 = 3442.688 N; B = 0.173788; E = 0.60376;
    # slip 50 %: past the peak, Bk = 8.6894 -> 2749.23 N
    (3200.0, 0.50, 2749.234856982423),
    # Fz = 4 kN: D = 4235.2 N, B = 0.184337, E = 0.614; slip 2 %: Bk = 0.368674 -> 2281.77 N
    (4000.0, 0.02, 2281.7749558501623),
])
def test_pacejka89_hand_values(fz, slip, expected):
    coeffs = T.tire_coefficients("pacejka89", "dry")
    # The hand values carry 16 digits; 1e-12 relative leaves room for libm rounding only.
    assert T.pacejka89(slip, fz, coeffs) == pytest.approx(expected, rel=1e-12)
    assert T.tire_force(T.TIRE_PACEJKA89, slip, fz, coeffs) == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize("road, fz, slip, expected", [
    # dry, slip 0.1: Bl = 1, atan(1) = 0.785398, x = 1 - 0.97*0.214602 = 0.791836,
    # atan(x) = 0.670104, sin(1.9*0.670104) = 0.955842 -> 3000*1.0*0.955842 = 2867.53 N
    ("dry", 3000.0, 0.1, 2867.5263092524237),
    # wet, slip 0.05: E = 1 so x = atan(0.6) = 0.540420, atan(x) = 0.495458,
    # sin(2.3*0.495458) = 0.908447 -> 3000*0.82*0.908447 = 2234.78 N
    ("wet", 3000.0, 0.05, 2234.779387681544),
    # snow, slip -0.2: x = atan(-1) = -0.785398, atan(x) = -0.665774,
    # sin(-1.331548) = -0.971516 -> 2500*0.3*(-0.971516) = -728.64 N
    ("snow", 2500.0, -0.2, -728.6371924862141),
    # ice, slip 0.3: x = atan(1.2) = 0.876058, atan(x) = 0.719429, sin(1.438858) = 0.991309
    # -> 2500*0.1*0.991309 = 247.83 N
    ("ice", 2500.0, 0.3, 247.82718520977176),
])
def test_bcde_hand_values(road, fz, slip, expected):
    coeffs = T.tire_coefficients("bcde", road)
    np.testing.assert_array_equal(coeffs[:4], PRESETS[road])
    assert T.magic_bcde(slip, fz, coeffs) == pytest.approx(expected, rel=1e-12)
    assert T.Tire("bcde", road).force(slip, fz) == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize("model", ["pacejka89", "bcde"])
def test_force_zero_at_zero_slip_or_no_load(model):
    tire = T.Tire(model, "dry")
    assert tire.force(0.0, 3000.0) == 0.0
    assert tire.force(0.1, 0.0) == 0.0      # wheel off the ground
    assert tire.force(0.1, -10.0) == 0.0


def test_wet_89_set_scales_b1_b2():
    dry = T.tire_coefficients("pacejka89", "dry")
    wet = T.tire_coefficients("pacejka89", "wet")
    np.testing.assert_allclose(wet[[1, 2]], WET_RATIO * np.array(B89)[[1, 2]], rtol=1e-15)
    np.testing.assert_array_equal(np.delete(wet, [1, 2]), np.delete(dry, [1, 2]))


# --- peaks --------------------------------------------------------------------------

def k89_at_peak(fz, ratio):
    """Slip [1] at the '89 peak in closed form: (1-E)*x + E*atan(x) = tan(pi/(2C)), x = B*k."""
    b = B89
    f = fz / 1000.0
    d = (ratio * b[1] * f + ratio * b[2]) * f
    bb = (b[3] * f * f + b[4] * f) * math.exp(-b[5] * f) / (b[0] * d)
    e = b[6] * f * f + b[7] * f + b[8]
    target = math.tan(math.pi / (2 * b[0]))
    x = brentq(lambda x: (1 - e) * x + e * math.atan(x) - target, 0.0, 100.0, xtol=1e-14)
    return x / bb / 100.0


@pytest.mark.parametrize("road", ["dry", "wet", "snow", "ice"])
@pytest.mark.parametrize("fz", [2000.0, FZ_FRONT])
def test_peak_of_pacejka89_presets(road, fz):
    ratio = ROAD_RATIO[road]
    s_num, f_num = coarse_then_golden(lambda s: mf89(s, fz, ratio))
    # Closed form: peak force = D, so mu = D/Fz = (b1*Fz_kN + b2)*ratio/1000.
    mu_closed = ratio * (B89[1] * fz / 1000.0 + B89[2]) / 1000.0
    s_closed = k89_at_peak(fz, ratio)
    assert f_num / fz == pytest.approx(mu_closed, rel=1e-12)
    assert s_num == pytest.approx(s_closed, abs=1e-7)     # golden search tolerance 1e-11, flat top
    mu, s = T.peak("pacejka89", road, fz)
    # peak() solves the same closed form by bisection (this test: brentq to 1e-14)
    assert mu == pytest.approx(mu_closed, rel=1e-14)
    assert s == pytest.approx(s_closed, abs=1e-13)
    assert T.tire_force(T.TIRE_PACEJKA89, s, fz, T.tire_coefficients("pacejka89", road)) \
        == pytest.approx(mu * fz, rel=1e-14)
    if road == "dry" and fz == 2000.0:
        # docs/model.md: peak mu about 1.1 at 2 kN, near 10-12 % slip
        assert 1.05 < mu < 1.15 and 0.09 < s < 0.13


def test_peak_without_a_closed_form_is_refused_by_name():
    # C <= 1 never reaches sin = 1; E > 1 bends x - E*(x - atan x) back down
    for c, e in ((1.0, 0.5), (1.9, 1.2), (1.05, 1.0)):
        with pytest.raises(ValueError, match="tire: .*peak"):
            T._magic_peak_x(c, e)
    with pytest.raises(ValueError, match="normal load > 0"):
        T.peak("pacejka89", "dry", 0.0)


def test_pacejka89_peak_slip_scales_with_the_road_ratio():
    # B ~ 1/D: scaling D by 0.82 scales B by 1/0.82, so the peak moves to 0.82 x the slip.
    s_dry = T.peak("pacejka89", "dry", FZ_FRONT)[1]
    s_wet = T.peak("pacejka89", "wet", FZ_FRONT)[1]
    assert s_wet == pytest.approx(WET_RATIO * s_dry, abs=2e-6)


@pytest.mark.parametrize("road", ["dry", "wet", "snow", "ice"])
def test_peak_of_bcde_presets(road):
    b, c, d, e = PRESETS[road]
    # peak where x - E*(x - atan x) = tan(pi/(2C)) with x = B*slip;
    # E = 1 gives x = tan(tan(pi/(2C)))
    target = math.tan(math.pi / (2 * c))
    if e == 1.0:
        s_closed = math.tan(target) / b
    else:
        s_closed = brentq(lambda x: x - e * (x - math.atan(x)) - target, 0.0, 100.0,
                          xtol=1e-14) / b
    fz = 3000.0
    s_num, f_num = coarse_then_golden(lambda s: mf_bcde(s, fz, road))
    assert f_num / fz == pytest.approx(d, rel=1e-12)
    assert s_num == pytest.approx(s_closed, abs=1e-7)
    mu, s = T.peak("bcde", road, fz)
    assert mu == pytest.approx(d, rel=1e-14)
    assert s == pytest.approx(s_closed, abs=1e-13)
    # Independent of the load for the constant-coefficient form
    assert T.peak("bcde", road, 1500.0)[1] == s


def test_known_bcde_peak_slips():
    # Closed-form numbers worked out by hand: snow tan(1)/5 = 0.311482, ice tan(1)/4 = 0.389352.
    assert T.peak("bcde", "snow", 3000.0)[1] == pytest.approx(0.311482, abs=1e-6)
    assert T.peak("bcde", "ice", 3000.0)[1] == pytest.approx(0.389352, abs=1e-6)


def test_unknown_model_or_road_is_rejected():
    with pytest.raises(ValueError, match="tire_model"):
        T.tire_coefficients("brush", "dry")
    with pytest.raises(ValueError, match="road.*gravel"):
        T.tire_coefficients("bcde", "gravel")


# --- slip ratio ------------------------------------------------------------------------

V_EPS = 0.5


@pytest.mark.parametrize("vw, vv, expected", [
    (22.0, 20.0, 2.0 / 22.0),       # traction: (Vw - Vv)/Vw
    (30.0, 20.0, 10.0 / 30.0),
    (18.0, 20.0, -2.0 / 20.0),      # braking: (Vw - Vv)/Vv
    (0.0, 20.0, -1.0),              # locked wheel
    (20.0, 0.0, 1.0),               # spinning at rest, above v_eps
    (20.0, 20.0, 0.0),
    (-22.0, -20.0, -2.0 / 22.0),    # reversing, wheel faster backwards: backward force
])
def test_slip_ratio_definitions_above_v_eps(vw, vv, expected):
    assert T.slip_ratio(vw, vv, V_EPS) == pytest.approx(expected, rel=1e-14, abs=1e-15)


@pytest.mark.parametrize("vw, vv, expected", [
    (0.2, 0.1, 0.1 / V_EPS),        # both below v_eps: (Vw - Vv)/v_eps, not 0.1/0.2 = 0.5
    (0.3, 0.0, 0.3 / V_EPS),        # starting from rest: grows linearly instead of jumping to 1
    (0.0, 0.3, -0.3 / V_EPS),
    (0.0, 0.0, 0.0),
    (0.7, 0.2, 0.5 / 0.7),          # Vw above v_eps: the ordinary traction definition again
])
def test_slip_ratio_regularisation_below_v_eps(vw, vv, expected):
    assert T.slip_ratio(vw, vv, V_EPS) == pytest.approx(expected, rel=1e-14, abs=1e-15)


@pytest.mark.parametrize("vv", [20.0, 1.0, 0.3])
def test_slip_ratio_sign_and_continuity_across_vw_equal_vv(vv):
    d = np.linspace(-1e-3, 1e-3, 2001)
    lam = np.array([T.slip_ratio(vv + x, vv, V_EPS) for x in d])
    assert np.all(np.sign(lam) == np.sign(d))
    # Continuous with bounded slope: no jump between neighbours beyond slope * step,
    # slope at most 1/max(Vv, v_eps) (plus second-order terms).
    step = d[1] - d[0]
    assert np.max(np.abs(np.diff(lam))) <= 1.01 * step / max(vv, V_EPS)
    # both sides meet at 0 with the same derivative 1/max(Vv, v_eps)
    slope_l = (lam[1000] - lam[999]) / step
    slope_r = (lam[1001] - lam[1000]) / step
    assert slope_l == pytest.approx(1.0 / max(vv, V_EPS), rel=1e-3)
    assert slope_r == pytest.approx(1.0 / max(vv, V_EPS), rel=1e-3)


def test_slip_ratio_is_bounded():
    rng = np.random.default_rng(7)
    for vw, vv in rng.uniform(0.0, 40.0, size=(2000, 2)):
        assert -1.0 <= T.slip_ratio(vw, vv, V_EPS) <= 1.0


@pytest.mark.parametrize("model", ["pacejka89", "bcde"])
@pytest.mark.parametrize("road", ["dry", "wet", "snow", "ice"])
@pytest.mark.parametrize("share", [0.3, 0.95, -0.6])
def test_slip_for_force_carries_the_force_below_the_peak(model, road, share):
    fz = 3100.0
    mu, s_peak = T.peak(model, road, fz)
    force = share * mu * fz
    slip = T.slip_for_force(model, road, fz, force)
    coeffs = T.tire_coefficients(model, road)
    mid = T.TIRE_MODELS[model]
    # independent root (scipy's brentq) on the stable side of the peak
    lo, hi = (0.0, s_peak) if force > 0 else (-s_peak, 0.0)
    ref = brentq(lambda s: T.tire_force(mid, s, fz, coeffs) - force, lo, hi, xtol=1e-15)
    assert slip == pytest.approx(ref, abs=1e-14)
    assert T.tire_force(mid, slip, fz, coeffs) == pytest.approx(force, rel=1e-12)
    assert 0 < abs(slip) < s_peak and (slip > 0) == (force > 0)


def test_slip_for_force_beyond_the_peak_names_the_road():
    mu, _ = T.peak("pacejka89", "ice", 3000.0)
    with pytest.raises(ValueError, match=r"road \(ice\) cannot carry"):
        T.slip_for_force("pacejka89", "ice", 3000.0, -1.01 * mu * 3000.0)
    assert T.slip_for_force("bcde", "dry", 3000.0, 0.0) == 0.0
