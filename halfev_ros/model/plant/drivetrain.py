# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Three-wheeler drivetrain and axle loads (layout ``three_wheeler``, paper 2, docs/model.md
sec. 7).

One free front wheel, two driven rear wheels: the motor drives the differential carrier
through a gear of ratio ``G``, an ideal open differential splits the carrier torque
equally. Referred to the carrier the motor runs the unchanged motor equations with the
carrier-referred constants ``G*Ke``, ``G*Kt``, ``G*p`` (:func:`carrier_referred`). The
tire forces depend on the normal loads, so the loads are implicit:
:func:`axle_loads_and_forces` solves them. Symbols, equations of motion and loads:
docs/modules.md, "drivetrain.py".
"""

import math

from halfev_ros.model.jit import njit
from halfev_ros.model.plant.chassis import aero_forces, smooth_sign
from halfev_ros.model.plant.layout import (
    AUX_MOTOR_SHAFT_TORQUE,
    AUX_MOTOR_SPEED,
    AUX_WHEELS_3W,
    E_POTENTIAL,
    E_ROLL_FRONT,
    E_ROLL_REAR,
    E_SLIP,
    ENV_COS_SLOPE,
    ENV_SIN_SLOPE,
    ENV_TIRE,
    ENV_WIND,
    M_DRAG,
    M_DV,
    M_DW,
    M_DWD,
    M_DWF,
    M_FRR,
    M_FTX,
    M_FXF,
    M_FXL,
    M_FXR,
    M_FZF,
    M_FZR,
    M_LIFT,
    M_MRR,
    M_MRRF,
    M_MRRL,
    M_MRRR,
    M_SLIP,
    M_SLIPF,
    M_SLIPL,
    M_SLIPR,
    M_TROAD,
    N_ENV_TIRE,
    P_AREA,
    P_B,
    P_CX,
    P_CZ,
    P_G,
    P_GEAR,
    P_H,
    P_J,
    P_JW,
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
    Y_THETA_D,
    Y_THETA_F,
    Y_V,
    Y_W,
    Y_WD,
    Y_WF,
)
from halfev_ros.model.plant.tire import slip_ratio, tire_force


def carrier_referred(gear_ratio, emf_constant, torque_constant, pole_pairs, motor_inertia,
                     driveshaft_inertia, viscous_friction):
    """Motor constants referred to the differential carrier through an ideal gear of ratio G.

    :returns: dict with ``ke`` = G*Ke [V s/rad], ``kt`` = G*Kt [N m/A],
        ``poles`` = G*p (electrical rad per carrier rad), ``inertia`` =
        G^2*Jm + Js [kg m^2] and ``friction`` = G^2*Bm [N m s/rad]
    """
    g = float(gear_ratio)
    return {
        "ke": g * emf_constant,
        "kt": g * torque_constant,
        "poles": g * pole_pairs,
        "inertia": g * g * motor_inertia + driveshaft_inertia,
        "friction": g * g * viscous_friction,
    }


@njit(cache=True, error_model="numpy")
def _ground_forces(tire_model, coeffs, slip_f, slip_l, slip_r, fzf, n_total):
    """(Fxf, Fxl, Fxr) [N] at front load ``fzf`` and rear loads (n_total - fzf)/2 [N]."""
    fzr = 0.5 * (n_total - fzf)
    return (tire_force(tire_model, slip_f, fzf, coeffs),
            tire_force(tire_model, slip_l, fzr, coeffs),
            tire_force(tire_model, slip_r, fzr, coeffs))


@njit(cache=True, error_model="numpy")
def axle_loads_and_forces(tire_model, coeffs, slip_f, slip_l, slip_r, n_total, rear_arm, k, guess):
    """Normal loads with load transfer and the three tire forces at these loads.

    Solves ``G(Fzf) = Fzf - N*rear_arm + k*(Fxf + Fxl + Fxr) = 0`` with
    ``rear_arm = l2/L`` and ``k = h/L`` (module docstring), the rear loads
    being ``(N - Fzf)/2``. A Newton step with the load-proportional slope
    ``dFx/dFz ~ Fx/Fz`` (exact for a load-proportional tire), then secant
    steps to a change below 1e-12*N; the forces of the last evaluated load are
    scaled to the converged one (Fx ~ Fz locally, within the same tolerance).
    The front load is kept within [0, N].

    :param n_total: N = m g cos(slope) - Faez [N]
    :param guess: start value of Fzf [N] (the previous solution; <= 0: static load)
    :returns: (Fzf, Fz of EACH rear wheel, Fxf, Fxl, Fxr), all in N
    """
    if n_total <= 0.0:
        return 0.0, 0.0, 0.0, 0.0, 0.0
    tol = 1e-12 * n_total
    f0 = guess if guess > 0.0 and guess < n_total else n_total * rear_arm
    a0, b0, c0 = _ground_forces(tire_model, coeffs, slip_f, slip_l, slip_r, f0, n_total)
    g0 = f0 - n_total * rear_arm + k * (a0 + b0 + c0)
    r0 = 0.5 * (n_total - f0)
    slope = 1.0 + k * (a0 / f0 - (b0 + c0) / (2.0 * r0 if r0 > 0.0 else 1.0))
    f1 = f0 - g0 / slope if slope > 0.1 else f0 - g0
    for _ in range(30):
        if f1 < 0.0:
            f1 = 0.0
        elif f1 > n_total:
            f1 = n_total
        if abs(f1 - f0) <= tol:
            r1 = 0.5 * (n_total - f1)
            sf = f1 / f0 if f0 > 0.0 else 0.0
            sr = r1 / r0 if r0 > 0.0 else 0.0
            return f1, r1, a0 * sf, b0 * sr, c0 * sr
        a1, b1, c1 = _ground_forces(tire_model, coeffs, slip_f, slip_l, slip_r, f1, n_total)
        g1 = f1 - n_total * rear_arm + k * (a1 + b1 + c1)
        if g1 == g0:
            return f1, 0.5 * (n_total - f1), a1, b1, c1
        f2 = f1 - g1 * (f1 - f0) / (g1 - g0)
        f0 = f1
        g0 = g1
        r0 = 0.5 * (n_total - f0)
        a0, b0, c0 = a1, b1, c1
        f1 = f2
    a1, b1, c1 = _ground_forces(tire_model, coeffs, slip_f, slip_l, slip_r, f1, n_total)
    return f1, 0.5 * (n_total - f1), a1, b1, c1


@njit(cache=True, error_model="numpy")
def three_wheeler_mechanics(y, p, env, te, out):
    """Three-wheeler derivatives and forces (equations in the module docstring) into ``out``.

    ``te`` is the carrier-referred motor torque G*Te [N m]. Fills every ``M_*`` entry:
    M_FTX, M_SLIP are the rear (driven) axle's total force [N] and mean slip, M_FZR its total
    load [N], M_FRR its rolling resistance as a force (Mrl + Mrr)/r [N], M_MRR the front
    wheel's rolling torque [N m].
    """
    r = p[P_R]
    v = y[Y_V]
    wc = y[Y_W]
    wd = y[Y_WD]
    wf = y[Y_WF]
    wl = wc - wd
    wr = wc + wd
    veps = p[P_VEPS]
    slip_f = slip_ratio(r * wf, v, veps)
    slip_l = slip_ratio(r * wl, v, veps)
    slip_r = slip_ratio(r * wr, v, veps)
    drag, lift = aero_forces(p[P_RHO], p[P_CX], p[P_CZ], p[P_AREA], v, env[ENV_WIND])
    mass = p[P_MASS]
    g = p[P_G]
    wheelbase = p[P_LF] + p[P_LR]
    n_total = mass * g * env[ENV_COS_SLOPE] - lift
    fzf, fzr, fxf, fxl, fxr = axle_loads_and_forces(
        int(p[P_TIRE]), env[ENV_TIRE:ENV_TIRE + N_ENV_TIRE], slip_f, slip_l, slip_r, n_total,
        p[P_LR] / wheelbase, p[P_H] / wheelbase, y[Y_FZ_MEMO])
    mu = p[P_MURR]
    vrr = p[P_VRR]
    mrf = mu * fzf * r * smooth_sign(r * wf, vrr)
    mrl = mu * fzr * r * smooth_sign(r * wl, vrr)
    mrr = mu * fzr * r * smooth_sign(r * wr, vrr)
    jw = p[P_JW]
    t_road = r * (fxl + fxr) + mrl + mrr
    out[M_DW] = (te - t_road - p[P_B] * wc) / (p[P_J] + 2.0 * jw)
    out[M_DV] = (fxf + fxl + fxr - drag - mass * g * env[ENV_SIN_SLOPE]) / mass
    out[M_SLIP] = 0.5 * (slip_l + slip_r)
    out[M_FTX] = fxl + fxr
    out[M_FZF] = fzf
    out[M_FZR] = 2.0 * fzr
    out[M_DRAG] = drag
    out[M_LIFT] = lift
    out[M_FRR] = (mrl + mrr) / r
    out[M_MRR] = mrf
    out[M_DWD] = (r * (fxl - fxr) + mrl - mrr) / (2.0 * jw)
    out[M_DWF] = -(r * fxf + mrf) / jw
    out[M_TROAD] = t_road
    out[M_FXF] = fxf
    out[M_FXL] = fxl
    out[M_FXR] = fxr
    out[M_SLIPF] = slip_f
    out[M_SLIPL] = slip_l
    out[M_SLIPR] = slip_r
    out[M_MRRF] = mrf
    out[M_MRRL] = mrl
    out[M_MRRR] = mrr


@njit(cache=True, error_model="numpy")
def three_wheeler_held_rates(y, p, te, mech, dy):
    """dwc/dt and dV/dt into ``dy`` with the road forces held in ``mech`` (schemes
    ``rk4_step_forces``, ``rk4_midpoint_forces``): only the carrier torque ``te`` = G*Te [N m]
    and the viscous friction move within the step."""
    dy[Y_W] = (te - mech[M_TROAD] - p[P_B] * y[Y_W]) / (p[P_J] + 2.0 * p[P_JW])
    dy[Y_V] = mech[M_DV]


@njit(cache=True, error_model="numpy")
def three_wheeler_rates(y, p, env, mech, dy):
    """Rates of the three-wheeler's own states (wd, theta_d, wf, theta_f) and its per-wheel
    rolling [W], tire slip [W] and potential [W] powers into ``dy``."""
    w = y[Y_W]
    v = y[Y_V]
    wd = y[Y_WD]
    wf = y[Y_WF]
    r = p[P_R]
    dy[Y_WD] = mech[M_DWD]
    dy[Y_THETA_D] = wd
    dy[Y_WF] = mech[M_DWF]
    dy[Y_THETA_F] = wf
    dy[E_ROLL_FRONT] = mech[M_MRRF] * wf
    dy[E_ROLL_REAR] = mech[M_MRRL] * (w - wd) + mech[M_MRRR] * (w + wd)
    dy[E_SLIP] = (mech[M_FXF] * (r * wf - v) + mech[M_FXL] * (r * (w - wd) - v)
                  + mech[M_FXR] * (r * (w + wd) - v))
    dy[E_POTENTIAL] = p[P_MASS] * p[P_G] * env[ENV_SIN_SLOPE] * v


@njit(cache=True, error_model="numpy")
def three_wheeler_outputs(y, p, te, mech, aux):
    """The three-wheeler's own plant_state values (layout.THREE_WHEELER_AUX order) into
    ``aux``: motor speed G*wc [rad/s], motor shaft torque Te [N m], then per wheel (front,
    rear left, rear right) normal load [N] (rear only), tire force [N], slip, wheel speed
    [rad/s] and [rpm], rolling resistance as a force [N]."""
    gear = p[P_GEAR]
    r = p[P_R]
    w = y[Y_W]
    aux[AUX_MOTOR_SPEED] = gear * w
    aux[AUX_MOTOR_SHAFT_TORQUE] = te / gear
    speeds = (y[Y_WF], w - y[Y_WD], w + y[Y_WD])
    loads = (mech[M_FZF], 0.5 * mech[M_FZR], 0.5 * mech[M_FZR])
    forces = (mech[M_FXF], mech[M_FXL], mech[M_FXR])
    slips = (mech[M_SLIPF], mech[M_SLIPL], mech[M_SLIPR])
    rolling = (mech[M_MRRF], mech[M_MRRL], mech[M_MRRR])
    j = AUX_WHEELS_3W
    for k in range(3):
        if k > 0:   # the front wheel's load is the common normal_load_front
            aux[j] = loads[k]
            j += 1
        aux[j] = forces[k]
        aux[j + 1] = slips[k]
        aux[j + 2] = speeds[k]
        aux[j + 3] = speeds[k] * (30.0 / math.pi)
        aux[j + 4] = rolling[k] / r
        j += 5
