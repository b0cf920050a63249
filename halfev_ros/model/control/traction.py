# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Traction control: a slip PI that limits the pair-current reference (docs/model.md sec. 5).

Between the speed PI and the current PI, per speed-loop sample: the slip ratio of the
speed loop's own measurements is held at a target slip ``s*`` below the tire's peak by a
clamped PI limit on ``|i|``; away from the limit the demand passes unchanged. The default
target is a share of the road's peak slip, estimated per sample from the measured slip,
tire force and front load (bisection on the road's scale ``rho``). Equations and the
estimate: docs/modules.md, "traction.py".
"""

import math

import numpy as np

from halfev_ros.model.control.pi import PIController, pi_step
from halfev_ros.model.jit import njit
from halfev_ros.model.plant.tire import (
    BCDE_B,
    BCDE_C,
    BCDE_E,
    TIRE_MODELS,
    TIRE_PACEJKA89,
    tire_coefficients,
    tire_force,
)

# Layout of the traction parameter vector: wheel radius r [m], fixed target slip s* [1]
# (0: estimated), the slip's speed floor v_min [m/s], the target's share of the estimated
# peak slip q [1], the tire model id (tire.TIRE_MODELS), then the dry tire coefficients.
TP_RADIUS, TP_TARGET, TP_SPEED_MIN, TP_SHARE, TP_MODEL, TP_TIRE = range(6)
N_TIRE = 9
N_TRACTION_PARAMS = TP_TIRE + N_TIRE
RHO_MIN = 0.02      # smallest road scale the estimate takes (ice is 0.1)
BISECTIONS = 40     # rho to 1e-12


@njit(cache=True, error_model="numpy")
def dry_peak_slip(model, fz, c):
    """Slip ratio of the dry curve's peak at load ``fz`` [N]: where
    ``C*atan(x - E*(x - atan x)) = pi/2``, ``x = B*k`` (Newton on x)."""
    if model == TIRE_PACEJKA89:
        fz_kn = 1e-3 * max(fz, 1.0)
        cc = c[0]
        d = (c[1] * fz_kn + c[2]) * fz_kn
        bb = (c[3] * fz_kn * fz_kn + c[4] * fz_kn) * math.exp(-c[5] * fz_kn) / (cc * d)
        e = c[6] * fz_kn * fz_kn + c[7] * fz_kn + c[8]
        per_unit = 100.0 * bb   # k is in percent
    else:
        bb, cc, e = c[BCDE_B], c[BCDE_C], c[BCDE_E]
        per_unit = bb
    goal = math.tan(0.5 * math.pi / cc)
    x = goal
    for _ in range(30):
        f = (1.0 - e) * x + e * math.atan(x) - goal
        x -= f / ((1.0 - e) + e / (1.0 + x * x))
    return x / per_unit


@njit(cache=True, error_model="numpy")
def road_scale(model, c, slip, force, fz):
    """The road scale ``rho`` in [RHO_MIN, 1] whose curve ``rho*F_dry(s/rho)`` passes through
    the measured (``slip``, ``force`` [N]) at load ``fz`` [N], both in the demand's
    direction; 1 without a point to fit (no slip or no force that way)."""
    if slip <= 0.0 or force <= 0.0 or fz <= 0.0:
        return 1.0
    if tire_force(model, slip, fz, c) <= force:
        return 1.0
    lo, hi = RHO_MIN, 1.0
    if lo * tire_force(model, slip / lo, fz, c) >= force:
        return lo
    for _ in range(BISECTIONS):
        mid = 0.5 * (lo + hi)
        if mid * tire_force(model, slip / mid, fz, c) < force:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


@njit(cache=True, error_model="numpy")
def target_slip(tp, sign, slip, force, fz):
    """The target slip s* of a sample: the fixed ``tp[TP_TARGET]``, or with it 0 the share
    of the road's peak slip estimated from the measured ``slip``, ``force`` [N] and front
    load ``fz`` [N] (module docstring); ``sign`` the demand's direction (+1, -1)."""
    if tp[TP_TARGET] > 0.0:
        return tp[TP_TARGET]
    model = int(tp[TP_MODEL])
    c = tp[TP_TIRE:TP_TIRE + N_TIRE]
    rho = road_scale(model, c, sign * slip, sign * force, fz)
    return tp[TP_SHARE] * rho * dry_peak_slip(model, fz, c)


@njit(cache=True, error_model="numpy")
def traction_sample(pi_state, pi_p, tp, demand, w, v, slip_m, force_m, fz_m):
    """One sample: the limited pair-current reference [A] for the speed PI's ``demand`` [A]
    from the wheel speed ``w`` [rad/s] and the vehicle speed ``v`` [m/s]; ``slip_m``,
    ``force_m`` [N], ``fz_m`` [N] are the measured slip, tire force and front load of the
    estimated target (``plant_state``; unused with a fixed target)."""
    wr = w * tp[TP_RADIUS]
    den = max(abs(wr), abs(v), tp[TP_SPEED_MIN])
    slip = (wr - v) / den
    sign = 1.0
    if demand < 0.0:
        slip = -slip
        sign = -1.0
    target = target_slip(tp, sign, slip_m, force_m, fz_m)
    limit = pi_step(pi_state, pi_p, target - slip)
    if demand >= 0.0:
        return min(demand, limit)
    return max(demand, -limit)


class TractionControl:
    """The slip PI (``pi``) and its parameter vector ``tp``, from the traction parameters.

    :param params: traction parameters; :param dt: speed-loop period [s]; :param radius: r [m]
    """

    def __init__(self, params, dt, radius):
        limit = params["current_limit"]
        self.pi = PIController(params["kp"], params["ki"], 0.0, limit, dt, "clamping")
        self.pi.reset(limit)   # no restriction until the slip reaches the target
        self.tp = np.zeros(N_TRACTION_PARAMS)
        self.tp[TP_RADIUS] = radius
        self.configure(params)

    def configure(self, params):
        """Target slip, gains and speed floor; take effect at the next sample."""
        self.tp[TP_TARGET] = params["target_slip"]
        self.tp[TP_SHARE] = params["target_share"]
        self.tp[TP_SPEED_MIN] = params["slip_speed_min"]
        self.tp[TP_MODEL] = TIRE_MODELS[params["tire_model"]]
        self.tp[TP_TIRE:TP_TIRE + N_TIRE] = tire_coefficients(params["tire_model"], "dry")
        self.pi.set_gains(params["kp"], params["ki"])

    def update(self, demand, w, v, slip=0.0, force=0.0, fz=0.0):
        """One sample: demand [A], wheel speed w [rad/s], vehicle speed v [m/s]; the measured
        slip, tire force [N] and front load [N] (plant_state) for the estimated target."""
        return traction_sample(self.pi.state, self.pi.p, self.tp, demand, w, v, slip, force,
                               fz)
