# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Half-vehicle (bicycle) chassis: aerodynamics, rolling resistance, slope, load transfer.

Longitudinal motion with drag, lift, rear rolling resistance and grade, and the normal
loads with load transfer (docs/model.md sec. 4; paper 1 sec. 2.2-3). The front load is
implicit in the tire force: :func:`front_normal_load` solves it (Newton steps with the
tire's load slope to an error below 1e-13 of the load). Equations:
docs/modules.md, "chassis.py".
"""

import math

from halfev_ros.model.jit import njit, njit_borrowing
from halfev_ros.model.plant.layout import (
    ENV_COS_SLOPE,
    ENV_SIN_SLOPE,
    ENV_TIRE,
    ENV_WIND,
    M_DRAG,
    M_DV,
    M_DW,
    M_FRR,
    M_FTX,
    M_FZF,
    M_FZR,
    M_LIFT,
    M_MRR,
    M_SLIP,
    N_ENV_TIRE,
    P_AREA,
    P_B,
    P_CX,
    P_CZ,
    P_G,
    P_H,
    P_J,
    P_LF,
    P_LR,
    P_MASS,
    P_MURR,
    P_R,
    P_RHO,
    P_TIRE,
    P_VEPS,
    P_VRR,
    Y_FZ_MEMO,
    Y_V,
    Y_W,
)
from halfev_ros.model.plant.tire import slip_ratio, tire_force, tire_force_and_load_slope


@njit(cache=True, error_model="numpy")
def smooth_sign(v, v0):
    """tanh(v/v0): the sign of ``v`` made smooth over ``v0`` [m/s] so resistances vanish at
    rest."""
    return math.tanh(v / v0)


@njit(cache=True, error_model="numpy")
def aero_forces(rho, cx, cz, area, vehicle_speed, head_wind):
    """(drag Faex, lift Faez) [N] at vehicle speed [m/s] against a head wind [m/s]."""
    vr = vehicle_speed + head_wind
    q = 0.5 * rho * area * vr
    return q * cx * abs(vr), q * cz * vr


@njit(cache=True, error_model="numpy")
def static_front_load(mass, g, slope, lf, lr, lift):
    """Front normal load [N] with no tire force: ``(Mv*g*cos(slope) - Faez)*lr/l``."""
    return (mass * g * math.cos(slope) - lift) * lr / (lf + lr)


# Newton steps of the load solve: at most this many; one below this fraction of the total
# load ends it (its square is below 1e-13 of the load).
NEWTON_STEPS = 30
NEWTON_ACCEPT = 1e-6


@njit_borrowing(cache=True, error_model="numpy")
def front_load_and_force(tire_model, coeffs, slip, mass, g, cos_slope, lf, lr, h, lift, c_rr,
                         guess):
    """(Fvf [N], Ftx [N]): front normal load with load transfer solved for the current slip,
    and the front tire force at that load.

    ``c_rr`` is the signed rolling resistance coefficient of the rear axle
    (``Frr_rear = c_rr*Fvr``). The load is kept within [0, Mv*g*cos(slope) - Faez].
    ``guess`` [N] starts the iteration (the previous solution; <= 0: the static load);
    the result does not depend on it beyond about 1e-13 of the load (Newton steps).
    """
    wheelbase = lf + lr
    n_total = mass * g * cos_slope - lift
    if n_total <= 0.0:
        return 0.0, 0.0
    k = h / wheelbase
    # g(F) = F*(1 + k*c_rr) + k*Ftx(F) - (N*lr/l + k*c_rr*N) = 0 by Newton steps with the
    # tire's own load slope; a step below NEWTON_ACCEPT*N leaves an error of the order of
    # its square (|g''/2g'| is about 2e-5/N): it is taken without a further evaluation
    rhs0 = n_total * lr / wheelbase + k * c_rr * n_total
    a = 1.0 + k * c_rr
    accept = NEWTON_ACCEPT * n_total
    f0 = guess if guess > 0.0 and guess <= n_total else n_total * lr / wheelbase
    for _ in range(NEWTON_STEPS):
        t0, s0 = tire_force_and_load_slope(tire_model, slip, f0, coeffs)
        slope = a + k * s0
        if slope < 0.5 * a:   # no tire load slope turns the solve back (kept monotone)
            slope = a
        f1 = f0 - (f0 * a + k * t0 - rhs0) / slope
        if f1 < 0.0:
            f1 = 0.0
        elif f1 > n_total:
            f1 = n_total
        if abs(f1 - f0) <= accept:
            return f1, t0 + s0 * (f1 - f0)
        f0 = f1
    return f0, tire_force(tire_model, slip, f0, coeffs)


@njit_borrowing(cache=True, error_model="numpy")
def front_normal_load(tire_model, coeffs, slip, mass, g, cos_slope, lf, lr, h, lift, c_rr, guess):
    """Front normal load Fvf [N] with load transfer solved (see :func:`front_load_and_force`)."""
    return front_load_and_force(tire_model, coeffs, slip, mass, g, cos_slope, lf, lr, h, lift,
                                c_rr, guess)[0]


@njit(cache=True, error_model="numpy", inline="always")
def half_ev_mechanics(y, p, env, te, out):
    """Wheel and chassis derivatives and road forces of layout ``half_ev`` into ``out``.

    ``te`` is the motor torque [N m]. Fills the first N_MECH_HALF_EV ``M_*`` entries:
    dw/dt [rad/s^2], dVv/dt [m/s^2], slip, Ftx, Fvf, Fvr, drag, lift [N], the rear rolling
    force Frr_rear [N] and the front rolling torque M_rr [N m] (docs/model.md sec. 3-4)::

        J*dw/dt   = Te - r*Ftx - mu_rr*Fvf*r*sgn(Vw) - B*w
        Mv*dVv/dt = Ftx - Faex - mu_rr*Fvr*sgn(Vv) - Mv*g*sin(slope)
    """
    w = y[Y_W]
    r = p[P_R]
    v = y[Y_V]
    vw = r * w
    cos_slope = env[ENV_COS_SLOPE]
    tire = env[ENV_TIRE:ENV_TIRE + N_ENV_TIRE]
    model = int(p[P_TIRE])
    lam = slip_ratio(vw, v, p[P_VEPS])
    drag, lift = aero_forces(p[P_RHO], p[P_CX], p[P_CZ], p[P_AREA], v, env[ENV_WIND])
    c_rr = p[P_MURR] * smooth_sign(v, p[P_VRR])
    mass = p[P_MASS]
    g = p[P_G]
    fvf, ftx = front_load_and_force(model, tire, lam, mass, g, cos_slope, p[P_LF], p[P_LR],
                                    p[P_H], lift, c_rr, y[Y_FZ_MEMO])
    fvr = mass * g * cos_slope - lift - fvf
    frr = c_rr * fvr
    mrr = p[P_MURR] * fvf * r * smooth_sign(vw, p[P_VRR])
    out[M_DW] = (te - r * ftx - mrr - p[P_B] * w) / p[P_J]
    out[M_DV] = (ftx - drag - frr - mass * g * env[ENV_SIN_SLOPE]) / mass
    out[M_SLIP] = lam
    out[M_FTX] = ftx
    out[M_FZF] = fvf
    out[M_FZR] = fvr
    out[M_DRAG] = drag
    out[M_LIFT] = lift
    out[M_FRR] = frr
    out[M_MRR] = mrr


@njit_borrowing(cache=True, error_model="numpy")
def half_ev_held_rates(y, p, env, te, mech, dy):
    """dw/dt and dVv/dt into ``dy`` with the road forces held in ``mech`` (the step's first
    stage, scheme ``rk4_step_forces``, or its midpoint, ``rk4_midpoint_forces``): only the
    motor torque ``te`` [N m] and the viscous friction move within the step."""
    w = y[Y_W]
    dy[Y_W] = (te - p[P_R] * mech[M_FTX] - mech[M_MRR] - p[P_B] * w) / p[P_J]
    dy[Y_V] = ((mech[M_FTX] - mech[M_DRAG] - mech[M_FRR]
                - p[P_MASS] * p[P_G] * env[ENV_SIN_SLOPE]) / p[P_MASS])


class HalfVehicleChassis:
    """Parameter holder with readable force functions (the kernel calls the same njit code).

    :param mass: Mv [kg]; :param cog_to_front: lf [m]; :param cog_to_rear: lr [m];
    :param cog_height: h [m]; :param drag_coefficient: Cx; :param lift_coefficient: Cz;
    :param frontal_area: S [m^2]; :param air_density: rho [kg/m^3];
    :param rolling_resistance: mu_rr; :param gravity: g [m/s^2]
    """

    def __init__(self, mass, cog_to_front, cog_to_rear, cog_height, drag_coefficient,
                 lift_coefficient, frontal_area, air_density, rolling_resistance, gravity=9.81):
        self.mass = mass
        self.lf = cog_to_front
        self.lr = cog_to_rear
        self.h = cog_height
        self.cx = drag_coefficient
        self.cz = lift_coefficient
        self.area = frontal_area
        self.rho = air_density
        self.mu_rr = rolling_resistance
        self.g = gravity

    def aero(self, vehicle_speed, head_wind=0.0):
        return aero_forces(self.rho, self.cx, self.cz, self.area, vehicle_speed, head_wind)

    def axle_loads(self, slope=0.0, lift=0.0, ground_force=0.0):
        """(Fvf, Fvr) [N] for a net ground force ``Ftx - Frr_rear`` [N] (explicit form)."""
        wheelbase = self.lf + self.lr
        n_total = self.mass * self.g * math.cos(slope) - lift
        fvf = n_total * self.lr / wheelbase - self.h * ground_force / wheelbase
        return fvf, n_total - fvf
