# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Longitudinal tire force: slip ratio and Pacejka's Magic Formula (docs/model.md sec. 3).

The slip ratio is one formula for traction and braking, ``(Vw - Vv) / max(|Vw|, |Vv|,
v_eps)``, continuous across ``Vw = Vv`` and regularised below ``v_eps`` [m/s] so the
wheel equation stays integrable from rest. Two Magic Formula forms: Pacejka '89
(``pacejka89``, ``Fz`` in kN, slip in percent) and constant coefficients (``bcde``).
Formulas: docs/modules.md, "tire.py".
"""

import math

import numpy as np

from halfev_ros.model.jit import njit, njit_borrowing
from halfev_ros.model.plant.roads import (  # noqa: F401 - the tire model's names too
    BCDE_B,
    BCDE_C,
    BCDE_D,
    BCDE_E,
    BCDE_PRESETS,
    N_BCDE,
    N_TIRE_COEFFS,
    PACEJKA89_B1,
    PACEJKA89_B2,
    PACEJKA89_DRY,
    ROAD_PEAK_RATIO,
    ROADS,
    TIRE_BCDE,
    TIRE_MODELS,
    TIRE_PACEJKA89,
)


def tire_coefficients(model, road):
    """Coefficient vector (length 9) for ``model`` ('pacejka89' or 'bcde') on ``road``.

    For 'bcde' the first four entries are B, C, D, E and the rest zero.
    """
    if model not in TIRE_MODELS:
        raise ValueError(f"tire_model: unknown model {model!r}, "
                         f"expected one of {sorted(TIRE_MODELS)}")
    if road not in BCDE_PRESETS:
        raise ValueError(f"road: unknown road surface {road!r}, expected one of {list(ROADS)}")
    out = np.zeros(N_TIRE_COEFFS)
    if model == "bcde":
        out[:N_BCDE] = BCDE_PRESETS[road]
    else:
        out[:] = PACEJKA89_DRY
        out[PACEJKA89_B1] *= ROAD_PEAK_RATIO[road]
        out[PACEJKA89_B2] *= ROAD_PEAK_RATIO[road]
    return out


@njit(cache=True, error_model="numpy")
def slip_ratio(wheel_circumferential_speed, vehicle_speed, v_eps):
    """Longitudinal slip ratio ``lambda = (Vw - Vv)/max(|Vw|, |Vv|, v_eps)`` (dimensionless)
    from the wheel circumferential and the vehicle speed [m/s], ``v_eps`` [m/s]."""
    den = max(abs(wheel_circumferential_speed), abs(vehicle_speed), v_eps)
    return (wheel_circumferential_speed - vehicle_speed) / den


@njit_borrowing(cache=True, error_model="numpy")
def pacejka89(slip, fz, b):
    """Pacejka '89 longitudinal force [N] at slip ratio ``slip`` and normal load ``fz`` [N];
    ``b`` = b0..b8 (module docstring, docs/model.md sec. 3). No force without load."""
    if fz <= 0.0:
        return 0.0
    c, d, bb, e = pacejka89_cdbe(fz, b)
    bk = bb * (100.0 * slip)   # B*k, k = 100*slip [%]
    return d * math.sin(c * math.atan(bk - e * (bk - math.atan(bk))))


@njit_borrowing(cache=True, error_model="numpy")
def pacejka89_cdbe(fz, b):
    """Pacejka '89 (C, D [N], B [1/%], E) at normal load ``fz`` [N] > 0 from b0..b8."""
    fz_kn = 1e-3 * fz
    c = b[0]
    d = (b[1] * fz_kn + b[2]) * fz_kn
    bb = (b[3] * fz_kn * fz_kn + b[4] * fz_kn) * math.exp(-b[5] * fz_kn) / (c * d)
    e = b[6] * fz_kn * fz_kn + b[7] * fz_kn + b[8]
    return c, d, bb, e


@njit_borrowing(cache=True, error_model="numpy")
def magic_bcde(slip, fz, coeffs):
    """Constant-coefficient Magic Formula force [N]:
    ``Fz*D*sin(C*atan(B*l - E*(B*l - atan(B*l))))``."""
    if fz <= 0.0:
        return 0.0
    bl = coeffs[BCDE_B] * slip
    return fz * coeffs[BCDE_D] * math.sin(
        coeffs[BCDE_C] * math.atan(bl - coeffs[BCDE_E] * (bl - math.atan(bl))))


@njit_borrowing(cache=True, error_model="numpy")
def pacejka89_and_load_slope(slip, fz, b):
    """(Ftx [N], dFtx/dFz [1]) of :func:`pacejka89` at ``slip`` and ``fz`` [N] (the force
    bit for bit that of :func:`pacejka89`; the slope by the chain rule through C, D, B, E)."""
    if fz <= 0.0:
        return 0.0, 0.0
    z = 1e-3 * fz
    c = b[0]
    d = (b[1] * z + b[2]) * z
    grow = math.exp(-b[5] * z)
    bcd = (b[3] * z * z + b[4] * z) * grow
    bb = bcd / (c * d)
    e = b[6] * z * z + b[7] * z + b[8]
    k = 100.0 * slip
    bk = bb * k
    at = math.atan(bk)
    phi = bk - e * (bk - at)
    psi = math.atan(phi)
    force = d * math.sin(c * psi)
    # derivatives with respect to z = Fz [kN]
    d_z = 2.0 * b[1] * z + b[2]
    bcd_z = ((2.0 * b[3] * z + b[4]) - b[5] * (b[3] * z * z + b[4] * z)) * grow
    bb_z = (bcd_z * d - bcd * d_z) / (c * d * d)
    e_z = 2.0 * b[6] * z + b[7]
    phi_z = bb_z * k * (1.0 - e + e / (1.0 + bk * bk)) - e_z * (bk - at)
    force_z = d_z * math.sin(c * psi) + d * math.cos(c * psi) * c * phi_z / (1.0 + phi * phi)
    return force, 1e-3 * force_z


@njit_borrowing(cache=True, error_model="numpy")
def tire_force_and_load_slope(model, slip, fz, coeffs):
    """(Ftx [N], dFtx/dFz [1]) of tire model id ``model``: the constant-coefficient force is
    proportional to the load."""
    if model == TIRE_PACEJKA89:
        return pacejka89_and_load_slope(slip, fz, coeffs)
    force = magic_bcde(slip, fz, coeffs)
    return force, (force / fz if fz > 0.0 else 0.0)


@njit_borrowing(cache=True, error_model="numpy")
def tire_force(model, slip, fz, coeffs):
    """Longitudinal tire force [N] of tire model id ``model`` (TIRE_PACEJKA89 or TIRE_BCDE)."""
    if model == TIRE_PACEJKA89:
        return pacejka89(slip, fz, coeffs)
    return magic_bcde(slip, fz, coeffs)


def _bisect_rising(rise, lo, hi):
    """The root of ``rise``, rising on [lo, hi] (``rise(lo) < 0 <= rise(hi)``), to the
    last bit: the closest float above which ``rise >= 0``."""
    while True:
        mid = 0.5 * (lo + hi)
        if mid in (lo, hi):
            return hi
        if rise(mid) < 0.0:
            lo = mid
        else:
            hi = mid


def _magic_peak_x(c, e):
    """``x = B*slip`` at the Magic Formula's peak: the root of ``(1-E)*x + E*atan(x) =
    tan(pi/(2C))``, where ``sin(C*atan(...))`` reaches 1 (needs ``C > 1`` and ``E <= 1``,
    true of every preset: the left side then rises monotonically). Bisection to the last
    bit: it is run once per road and load, and needs no optimisation library at start-up."""
    if not (c > 1.0 and e <= 1.0):
        raise ValueError(f"tire: no closed-form peak for C={c}, E={e} (needs C > 1, E <= 1)")
    target = math.tan(math.pi / (2.0 * c))

    def rise(x):
        return (1.0 - e) * x + e * math.atan(x) - target

    lo, hi = 0.0, 1.0
    while rise(hi) < 0.0:
        if hi > 1e12:   # E = 1: atan(x) stays below pi/2; C > 1 makes the target smaller
            raise ValueError(f"tire: the peak of C={c}, E={e} is not reached")
        lo, hi = hi, 2.0 * hi
    return _bisect_rising(rise, lo, hi)


def peak(model, road, fz):
    """(peak friction coefficient, slip ratio at the peak) of ``model`` on ``road`` at load
    ``fz`` [N] > 0, on the traction side (slip in (0, 1]).

    Closed form: ``D*sin(C*atan(x - E*(x - atan x)))`` peaks at ``D`` where the sine is 1
    (``_magic_peak_x``); a peak beyond slip 1 gives the force at slip 1.
    """
    if not fz > 0.0:
        raise ValueError(f"tire: the peak needs a normal load > 0, got {fz} N")
    coeffs = tire_coefficients(model, road)
    if model == "bcde":
        b, c, d, e = coeffs[:N_BCDE]
        slip = _magic_peak_x(c, e) / b
        mu = d
    else:
        c, d, bb, e = pacejka89_cdbe(fz, coeffs)
        slip = _magic_peak_x(c, e) / bb / 100.0   # k = 100*slip, in percent
        mu = d / fz
    if slip > 1.0:   # still rising at slip 1: the traction side's largest force is there
        return tire_force(TIRE_MODELS[model], 1.0, fz, coeffs) / fz, 1.0
    return float(mu), float(slip)


def slip_for_force(model, road, fz, force):
    """Slip ratio at which the tire of ``model`` on ``road`` carries ``force`` [N] at load
    ``fz`` [N] (negative: braking), on the stable side of the peak; ValueError naming the
    road when the force is beyond it. The Magic Formula rises monotonically from slip 0 to
    the peak (odd in the slip), so bisection finds it to the last bit."""
    mu_peak, slip_peak = peak(model, road, fz)
    if abs(force) > mu_peak * fz:
        raise ValueError(f"no steady state: the road ({road}) cannot carry {force:.0f} N "
                         f"at a load of {fz:.0f} N")
    if abs(force) < 1e-9:
        return 0.0
    coeffs = tire_coefficients(model, road)
    mid = TIRE_MODELS[model]
    size = abs(force)

    def rise(s):
        return tire_force(mid, s, fz, coeffs) - size

    slip = _bisect_rising(rise, 0.0, slip_peak)
    return slip if force > 0 else -slip


class Tire:
    """A tire on a road: force from slip and load, with the regularised slip ratio.

    :param model: 'pacejka89' or 'bcde'
    :param road: 'dry', 'wet', 'snow' or 'ice'
    :param slip_velocity_eps: v_eps [m/s] of the slip regularisation
    """

    def __init__(self, model="pacejka89", road="dry", slip_velocity_eps=0.5):
        self.model = model
        self.model_id = TIRE_MODELS.get(model)
        self.coeffs = tire_coefficients(model, road)
        self.v_eps = float(slip_velocity_eps)

    def slip(self, wheel_circumferential_speed, vehicle_speed):
        return slip_ratio(wheel_circumferential_speed, vehicle_speed, self.v_eps)

    def force(self, slip, fz):
        """Longitudinal force [N] at slip ratio ``slip`` and normal load ``fz`` [N]."""
        return tire_force(self.model_id, slip, fz, self.coeffs)
