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

from halfev_ros.model.jit import njit

TIRE_PACEJKA89 = 0
TIRE_BCDE = 1
TIRE_MODELS = {"pacejka89": TIRE_PACEJKA89, "bcde": TIRE_BCDE}

# Pacejka '89 passenger tyre, dry road: b0..b8 (docs/model.md sec. 3, from the published '89 set).
PACEJKA89_DRY = (1.65, -21.3, 1144.0, 49.6, 226.0, 0.069, -0.006, 0.056, 0.486)

# Constant-coefficient road presets (B, C, D, E), the widely used set quoted in
# docs/model.md sec. 3.
BCDE_PRESETS = {
    "dry": (10.0, 1.9, 1.0, 0.97),
    "wet": (12.0, 2.3, 0.82, 1.0),
    "snow": (5.0, 2.0, 0.3, 1.0),
    "ice": (4.0, 2.0, 0.1, 1.0),
}

# Slots of the constant-coefficient vector; the '89 vector holds b0..b8 at indices 0..8.
BCDE_B, BCDE_C, BCDE_D, BCDE_E = range(4)
N_BCDE = 4
PACEJKA89_B1, PACEJKA89_B2 = 1, 2     # b1, b2: the peak force D = (b1*Fz + b2)*Fz

# No '89 sets are published for other surfaces: b1 and b2 (hence D, the peak
# force) are scaled by the peak-friction ratio of the BCDE presets to dry.
ROAD_PEAK_RATIO = {name: c[BCDE_D] / BCDE_PRESETS["dry"][BCDE_D]
                   for name, c in BCDE_PRESETS.items()}
ROADS = tuple(BCDE_PRESETS)

N_TIRE_COEFFS = 9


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


@njit(cache=True, error_model="numpy")
def pacejka89(slip, fz, b):
    """Pacejka '89 longitudinal force [N] at slip ratio ``slip`` and normal load ``fz`` [N];
    ``b`` = b0..b8 (module docstring, docs/model.md sec. 3). No force without load."""
    if fz <= 0.0:
        return 0.0
    fz_kn = 1e-3 * fz
    k = 100.0 * slip
    c = b[0]
    d = (b[1] * fz_kn + b[2]) * fz_kn
    bb = (b[3] * fz_kn * fz_kn + b[4] * fz_kn) * math.exp(-b[5] * fz_kn) / (c * d)
    e = b[6] * fz_kn * fz_kn + b[7] * fz_kn + b[8]
    bk = bb * k
    return d * math.sin(c * math.atan(bk - e * (bk - math.atan(bk))))


@njit(cache=True, error_model="numpy")
def magic_bcde(slip, fz, coeffs):
    """Constant-coefficient Magic Formula force [N]:
    ``Fz*D*sin(C*atan(B*l - E*(B*l - atan(B*l))))``."""
    if fz <= 0.0:
        return 0.0
    bl = coeffs[BCDE_B] * slip
    return fz * coeffs[BCDE_D] * math.sin(
        coeffs[BCDE_C] * math.atan(bl - coeffs[BCDE_E] * (bl - math.atan(bl))))


@njit(cache=True, error_model="numpy")
def tire_force(model, slip, fz, coeffs):
    """Longitudinal tire force [N] of tire model id ``model`` (TIRE_PACEJKA89 or TIRE_BCDE)."""
    if model == TIRE_PACEJKA89:
        return pacejka89(slip, fz, coeffs)
    return magic_bcde(slip, fz, coeffs)


def peak(model, road, fz):
    """(peak friction coefficient, slip ratio at the peak) of ``model`` on ``road`` at load
    ``fz`` [N].

    Found numerically on the traction side (slip in (0, 1]).
    """
    from scipy.optimize import minimize_scalar

    coeffs = tire_coefficients(model, road)
    mid = TIRE_MODELS[model]
    grid = np.linspace(1e-4, 1.0, 2001)
    forces = np.array([tire_force(mid, s, fz, coeffs) for s in grid])
    i = int(np.argmax(forces))
    lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, grid.size - 1)]
    res = minimize_scalar(lambda s: -tire_force(mid, s, fz, coeffs), bounds=(lo, hi),
                          method="bounded", options={"xatol": 1e-10})
    return -res.fun / fz, float(res.x)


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
