"""The plant kernel: inverter + BLDC motor + wheel/tire + chassis, integrated per control tick.

State vector ``Y`` (SI units)::

    0..2  ia, ib, ic           phase currents [A]
    3     theta_m              wheel (= rotor) angle [rad]
    4     w                    wheel speed [rad/s]
    5     Vv                   vehicle speed [m/s]
    6     x                    distance travelled [m]
    7..   energy integrals [J] (see ``E_*``), integrated with the state

Electrical model (MODEL.md sec. 1-2). Each inverter leg k has an upper and
a lower switch duty ``up_k``, ``lo_k`` (averaged inverter) or on/off state
(switching inverter). Over the time both are off the freewheel diodes set the
terminal: 0 V while ``i_k > 0`` (lower diode), ``Vdc`` while ``i_k < 0``
(upper diode). A fully switched-off phase with zero current floats
(``di_k/dt = 0``, terminal at ``v_n + e_k``) until its terminal would leave
the DC rails, when a diode starts to conduct. The terminal voltage of a
connected phase is ``a_k*Vdc`` with ``a_k`` the fraction of time its upper
device (switch or diode) conducts; the DC-link current is
``i_dc = sum_k a_k*i_k``. The star point follows from the connected set C::

    v_n = sum_{k in C} (v_k - e_k) / |C|       (sum of connected currents is 0)

When a freewheeling current reaches zero inside a step, the step is split at
the crossing (linear interpolation of the current), the current is set to
exactly zero and the phase floats for the rest of the step. After every step
``ia + ib + ic`` is projected back to zero on the connected phases, so the
sum cannot drift over millions of commutations.

Mechanical model, layout ``half_ev`` (MODEL.md sec. 3-4)::

    J*dw/dt   = Te - r*Ftx - mu_rr*Fvf*r*sgn(Vw) - B*w
    Mv*dVv/dt = Ftx - Faex - mu_rr*Fvr*sgn(Vv) - Mv*g*sin(slope)

with the regularised slip, Magic Formula tire force and implicit load
transfer of :mod:`.tire` and :mod:`.chassis` (``sgn`` smoothed by tanh over
``rolling_velocity_eps``). Layout ``motor_bench``: the motor on a test bench,
``J*dw/dt = Te - T_load - B*w`` with the load torque from the environment.

Layout ``three_wheeler`` (paper 2): free front wheel, rear wheels driven by
the motor through a reduction gear and an open differential; equations in
:mod:`.drivetrain`. There ``theta_m`` and ``w`` (indices 3, 4) are the
differential carrier's angle and speed (the mean of the rear wheels), the
motor constants in the parameter vector are carrier-referred (``P_KE`` =
G*Ke, ``P_KT`` = G*Kt, ``P_POLES`` = G*p, ``P_J`` = G^2*Jm + Js, ``P_B`` =
G^2*Bm, packed by :func:`.system.pack_params`), so the electrical equations
are the same code for every layout, and four more states follow the energy
integrals::

    19    wd                   half the rear speed difference [rad/s] (wl = w - wd, wr = w + wd)
    20    theta_d              its angle [rad]
    21    wf                   front wheel speed [rad/s]
    22    theta_f              front wheel angle [rad]

These are integrated only in that layout (loop bounds ``_n_extra``), so the
other layouts execute exactly the arithmetic they did without them.

Integration: classical RK4 with a fixed step of at most ``integration_step``
(averaged inverter) or at most min(integration_step, 1/(20*f_pwm)) between
the carrier events (switching inverter, centre-aligned triangular carrier
starting at t = 0 with its peak, upper switch on while carrier < duty).
The conduction pattern is fixed within a step; all is deterministic.

Scheme ``rk4_step_forces`` (default) evaluates the road forces (tire force
with the implicit load transfer, aero, rolling) at the first stage of each
step and holds them over its four stages, while the electrical states, the
torque and all velocities are integrated to fourth order. The held forces
are what costs most (Pacejka '89 with the load iteration); measured on the
paper scenario against full RK4 at 5 us, with a 25 us step: vehicle speed
within 1e-5 km/h, pair current within 4 mA, DC energy within 1e-8 relative,
at twice the speed of full RK4 (``rk4``, kept as the reference scheme).
"""

import math

import numpy as np
from numba import njit

from halfev_ros.model.plant.chassis import aero_forces, front_load_and_force, smooth_sign
from halfev_ros.model.control.commutation import hall_code, pair_current
from halfev_ros.model.plant.drivetrain import axle_loads_and_forces
from halfev_ros.model.plant.motor import phase_shapes
from halfev_ros.model.plant.tire import slip_ratio

# ---- parameter vector layout ------------------------------------------------
(P_RS, P_LC, P_KE, P_KT, P_POLES, P_J, P_B, P_R, P_MASS, P_G, P_LF, P_LR, P_H,
 P_CX, P_CZ, P_AREA, P_RHO, P_MURR, P_VEPS, P_VRR, P_TIRE, P_HALL_OFFSET,
 P_INVERTER, P_FPWM, P_STEP, P_LAYOUT, P_SCHEME, P_GEAR, P_JW) = range(29)
NP = 29               # P_GEAR: gear ratio G; P_JW: inertia of each wheel (three_wheeler)

SCHEME_RK4 = 0
SCHEME_STEP_FORCES = 1
SCHEMES = {"rk4": SCHEME_RK4, "rk4_step_forces": SCHEME_STEP_FORCES}

LAYOUT_HALF_EV = 0
LAYOUT_MOTOR_BENCH = 1
LAYOUT_THREE_WHEELER = 2
LAYOUTS = {"half_ev": LAYOUT_HALF_EV, "motor_bench": LAYOUT_MOTOR_BENCH,
           "three_wheeler": LAYOUT_THREE_WHEELER}
INVERTER_AVERAGED = 0
INVERTER_SWITCHING = 1
INVERTER_MODES = {"averaged": INVERTER_AVERAGED, "switching": INVERTER_SWITCHING}

# ---- environment vector (sampled by the caller, constant over a tick) --------
ENV_SLOPE, ENV_WIND, ENV_VDC, ENV_LOAD_TORQUE, ENV_PEAK_MU, ENV_COS_SLOPE, ENV_SIN_SLOPE = range(7)
ENV_TIRE = 7          # start of the 9 tire coefficients
NENV = 16

# ---- state vector layout -----------------------------------------------------
Y_IA, Y_IB, Y_IC, Y_THETA, Y_W, Y_V, Y_X = range(7)
N_PHYSICAL = 7
(E_DC, E_COPPER, E_VISCOUS, E_AERO, E_ROLL_FRONT, E_ROLL_REAR, E_SLIP, E_POTENTIAL,
 E_LOAD, E_REGEN, E_DRAWN) = range(7, 18)
Y_FZ_MEMO = 18        # last front load [N]: only the start value of the load iteration
Y_WD, Y_THETA_D, Y_WF, Y_THETA_F = range(19, 23)   # three_wheeler only (module docstring)
Y_EXTRA = 19
N_EXTRA = 4
NY = 23
N_INTEGRATED = 18
ENERGY_NAMES = ("dc", "copper", "viscous", "aero", "rolling_front", "rolling_rear",
                "tire_slip", "potential", "load", "regenerated", "drawn")

# ---- mechanical work vector (filled by _mechanics, held over a step) ----------
(M_DW, M_DV, M_SLIP, M_FTX, M_FZF, M_FZR, M_DRAG, M_LIFT, M_FRR, M_MRR,
 M_DWD, M_DWF, M_TROAD, M_FXF, M_FXL, M_FXR, M_SLIPF, M_SLIPL, M_SLIPR,
 M_MRRF, M_MRRL, M_MRRR) = range(22)
NMECH = 22            # half_ev and motor_bench use the first 10
NWORK = 3 + NMECH     # length of each row of the step work array (>= NY)

# ---- auxiliary outputs (contract.PLANT_STATE order) --------------------------
NAUX = 22
# three_wheeler appends these (filled by ``evaluate`` in this order; units in system.py).
# The front wheel's normal load is the common normal_load_front.
WHEELS_3W = ("front", "rear_left", "rear_right")
THREE_WHEELER_AUX = (("motor_speed", "motor_shaft_torque")
                     + tuple(f"{q}_{w}" for w in WHEELS_3W
                             for q in ("normal_load", "tire_force", "slip", "wheel_speed", "wheel_rpm",
                                       "rolling_force")
                             if (q, w) != ("normal_load", "front")))
NAUX_3W = NAUX + len(THREE_WHEELER_AUX)


@njit(cache=True, error_model="numpy", inline="always")
def _conduction(y, p, up, lo, vdc, theta_e, w, a, conn):
    """Decide, for the phase currents in ``y``, each phase's upper-conduction fraction ``a``
    and whether it is connected. Returns the number of connected phases."""
    n = 0
    for k in range(3):
        u = up[k]
        d = lo[k]
        if u + d > 1.0 + 1e-12:  # shoot-through is refused: the leg is opened
            u = 0.0
            d = 0.0
        off = 1.0 - u - d
        i = y[Y_IA + k]
        conn[k] = True
        if off <= 0.0:
            a[k] = u
        elif i > 0.0:
            a[k] = u
        elif i < 0.0:
            a[k] = u + off
        elif u + d > 0.0:
            a[k] = u / (u + d)
        else:
            conn[k] = False
            a[k] = 0.0
        if conn[k]:
            n += 1
    if n == 3:
        return n
    f = phase_shapes(theta_e)
    if n < 2:
        # no current path yet: a diode pair starts to conduct (the motor rectifies into the
        # bus) once the back-EMF across the open terminals exceeds what the rails allow
        ke_w = p[P_KE] * w
        if n == 0:
            kmax = 0
            kmin = 0
            for k in range(1, 3):
                if f[k] * ke_w > f[kmax] * ke_w:
                    kmax = k
                if f[k] * ke_w < f[kmin] * ke_w:
                    kmin = k
            if ke_w * (f[kmax] - f[kmin]) > vdc:
                conn[kmax] = True
                a[kmax] = 1.0
                conn[kmin] = True
                a[kmin] = 0.0
                n = 2
        else:
            c = 0
            for k in range(3):
                if conn[k]:
                    c = k
            vn = a[c] * vdc - ke_w * f[c]
            best = -1
            worst = 0.0
            best_a = 0.0
            for k in range(3):
                if not conn[k]:
                    vt = vn + ke_w * f[k]
                    if vt - vdc > worst:
                        worst = vt - vdc
                        best = k
                        best_a = 1.0
                    elif -vt > worst:
                        worst = -vt
                        best = k
                        best_a = 0.0
            if best >= 0:
                conn[best] = True
                a[best] = best_a
                n = 2
    if n == 2:
        # a floating phase starts to conduct through a diode if its terminal leaves the rails
        vn = 0.0
        for k in range(3):
            if conn[k]:
                vn += a[k] * vdc - p[P_KE] * w * f[k]
        vn *= 0.5
        for k in range(3):
            if not conn[k]:
                vt = vn + p[P_KE] * w * f[k]
                if vt > vdc:
                    conn[k] = True
                    a[k] = 1.0
                    n += 1
                elif vt < 0.0:
                    conn[k] = True
                    a[k] = 0.0
                    n += 1
    return n


@njit(cache=True, error_model="numpy")
def _mechanics_three_wheeler(y, p, env, te, out):
    """Three-wheeler derivatives and forces (equations in :mod:`.drivetrain`).

    ``te`` is the carrier-referred motor torque G*Te [N m]. Fills every
    ``M_*`` entry of ``out``: M_FTX, M_SLIP are the rear (driven) axle's
    total force and mean slip, M_FZR its total load, M_FRR its rolling
    resistance as a force (Mrl + Mrr)/r, M_MRR the front wheel's rolling torque.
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
        int(p[P_TIRE]), env[ENV_TIRE:ENV_TIRE + 9], slip_f, slip_l, slip_r, n_total,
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


@njit(cache=True, error_model="numpy", inline="always")
def _mechanics(y, p, env, te, out):
    """Mechanical derivatives and forces into ``out`` (``M_*`` layout). half_ev and
    motor_bench fill the first ten: dw, dV, slip, Ftx, Fvf, Fvr, drag, lift,
    Frr_rear, M_rr_front."""
    w = y[Y_W]
    if p[P_LAYOUT] == LAYOUT_MOTOR_BENCH:
        out[0] = (te - env[ENV_LOAD_TORQUE] - p[P_B] * w) / p[P_J]
        for i in range(1, 10):
            out[i] = 0.0
        return
    if p[P_LAYOUT] == LAYOUT_THREE_WHEELER:
        _mechanics_three_wheeler(y, p, env, te, out)
        return
    r = p[P_R]
    v = y[Y_V]
    vw = r * w
    cos_slope = env[ENV_COS_SLOPE]
    tire = env[ENV_TIRE:ENV_TIRE + 9]
    model = int(p[P_TIRE])
    lam = slip_ratio(vw, v, p[P_VEPS])
    drag, lift = aero_forces(p[P_RHO], p[P_CX], p[P_CZ], p[P_AREA], v, env[ENV_WIND])
    c_rr = p[P_MURR] * smooth_sign(v, p[P_VRR])
    mass = p[P_MASS]
    g = p[P_G]
    fvf, ftx = front_load_and_force(model, tire, lam, mass, g, cos_slope, p[P_LF], p[P_LR], p[P_H],
                                    lift, c_rr, y[Y_FZ_MEMO])
    fvr = mass * g * cos_slope - lift - fvf
    frr = c_rr * fvr
    mrr = p[P_MURR] * fvf * r * smooth_sign(vw, p[P_VRR])
    out[0] = (te - r * ftx - mrr - p[P_B] * w) / p[P_J]
    out[1] = (ftx - drag - frr - mass * g * env[ENV_SIN_SLOPE]) / mass
    out[2] = lam
    out[3] = ftx
    out[4] = fvf
    out[5] = fvr
    out[6] = drag
    out[7] = lift
    out[8] = frr
    out[9] = mrr


@njit(cache=True, error_model="numpy", inline="always")
def _rhs(y, p, env, a, conn, n_conn, dy, mech, full):
    """dY/dt for a fixed conduction pattern (``a``, ``conn``).

    With ``full`` the road forces (tire, load transfer, aero, rolling) are
    evaluated into ``mech``; otherwise the values already in ``mech`` are used.
    """
    vdc = env[ENV_VDC]
    theta_e = p[P_POLES] * y[Y_THETA]
    w = y[Y_W]
    ke = p[P_KE]
    rs = p[P_RS]
    lc = p[P_LC]
    f0, f1, f2 = phase_shapes(theta_e)
    e0 = ke * w * f0
    e1 = ke * w * f1
    e2 = ke * w * f2
    ia = y[Y_IA]
    ib = y[Y_IB]
    ic = y[Y_IC]
    if n_conn >= 2:
        vn = 0.0
        if conn[0]:
            vn += a[0] * vdc - e0
        if conn[1]:
            vn += a[1] * vdc - e1
        if conn[2]:
            vn += a[2] * vdc - e2
        vn /= n_conn
        da = (a[0] * vdc - rs * ia - e0 - vn) / lc if conn[0] else 0.0
        db = (a[1] * vdc - rs * ib - e1 - vn) / lc if conn[1] else 0.0
        dc = (a[2] * vdc - rs * ic - e2 - vn) / lc if conn[2] else 0.0
        # keep sum(di/dt) = 0 exactly: the last connected phase takes the balance
        if conn[2]:
            dc = -(da + db)
        elif conn[1]:
            db = -(da + dc)
        else:
            da = -(db + dc)
    else:
        da = 0.0
        db = 0.0
        dc = 0.0
    dy[Y_IA] = da
    dy[Y_IB] = db
    dy[Y_IC] = dc
    te = p[P_KT] * (f0 * ia + f1 * ib + f2 * ic)
    v = y[Y_V]
    layout = p[P_LAYOUT]
    if full or layout == LAYOUT_MOTOR_BENCH:
        _mechanics(y, p, env, te, mech)
        dy[Y_W] = mech[0]
        dy[Y_V] = mech[1]
    elif layout == LAYOUT_HALF_EV:
        dy[Y_W] = (te - p[P_R] * mech[3] - mech[9] - p[P_B] * w) / p[P_J]
        dy[Y_V] = (mech[3] - mech[6] - mech[8] - p[P_MASS] * p[P_G] * env[ENV_SIN_SLOPE]) / p[P_MASS]
    else:
        # held road forces: only the motor torque and friction move within the step
        dy[Y_W] = (te - mech[M_TROAD] - p[P_B] * w) / (p[P_J] + 2.0 * p[P_JW])
        dy[Y_V] = mech[M_DV]
    dy[Y_THETA] = w
    dy[Y_X] = v
    pdc = vdc * (a[0] * ia * conn[0] + a[1] * ib * conn[1] + a[2] * ic * conn[2])
    dy[E_DC] = pdc
    dy[E_COPPER] = rs * (ia * ia + ib * ib + ic * ic)
    dy[E_VISCOUS] = p[P_B] * w * w
    dy[E_AERO] = mech[6] * v
    dy[E_ROLL_FRONT] = mech[9] * w
    dy[E_ROLL_REAR] = mech[8] * v
    dy[E_SLIP] = mech[3] * (p[P_R] * w - v)
    dy[E_POTENTIAL] = p[P_MASS] * p[P_G] * env[ENV_SIN_SLOPE] * v if p[P_LAYOUT] == LAYOUT_HALF_EV else 0.0
    dy[Y_FZ_MEMO] = 0.0
    dy[E_LOAD] = env[ENV_LOAD_TORQUE] * w if p[P_LAYOUT] == LAYOUT_MOTOR_BENCH else 0.0
    dy[E_REGEN] = -pdc if pdc < 0.0 else 0.0
    dy[E_DRAWN] = pdc if pdc > 0.0 else 0.0
    if layout == LAYOUT_THREE_WHEELER:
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


@njit(cache=True, error_model="numpy", inline="always")
def _n_extra(p):
    """Number of states after the energy integrals that this layout integrates."""
    return N_EXTRA if p[P_LAYOUT] == LAYOUT_THREE_WHEELER else 0


@njit(cache=True, error_model="numpy")
def _rk4(y, p, env, a, conn, n_conn, h, out, k1, k2, k3, k4, tmp, mech):
    """One classical RK4 step. Scheme ``rk4_step_forces`` evaluates the road forces at
    the first stage only and holds them over the step (see the module docstring)."""
    full = p[P_SCHEME] == SCHEME_RK4
    n_extra = _n_extra(p)
    _rhs(y, p, env, a, conn, n_conn, k1, mech, True)
    # the energy integrals do not feed back: stages need the physical states only
    for i in range(N_PHYSICAL):
        tmp[i] = y[i] + 0.5 * h * k1[i]
    for i in range(Y_EXTRA, Y_EXTRA + n_extra):
        tmp[i] = y[i] + 0.5 * h * k1[i]
    tmp[Y_FZ_MEMO] = y[Y_FZ_MEMO]
    _rhs(tmp, p, env, a, conn, n_conn, k2, mech, full)
    for i in range(N_PHYSICAL):
        tmp[i] = y[i] + 0.5 * h * k2[i]
    for i in range(Y_EXTRA, Y_EXTRA + n_extra):
        tmp[i] = y[i] + 0.5 * h * k2[i]
    _rhs(tmp, p, env, a, conn, n_conn, k3, mech, full)
    for i in range(N_PHYSICAL):
        tmp[i] = y[i] + h * k3[i]
    for i in range(Y_EXTRA, Y_EXTRA + n_extra):
        tmp[i] = y[i] + h * k3[i]
    _rhs(tmp, p, env, a, conn, n_conn, k4, mech, full)
    for i in range(Y_EXTRA + n_extra):
        out[i] = y[i] + (h / 6.0) * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])


@njit(cache=True, error_model="numpy", inline="always")
def _project_currents(y, conn):
    """Remove the rounding residue of ia + ib + ic from the connected phases."""
    n = 0
    for k in range(3):
        if conn[k]:
            n += 1
    if n == 0:
        return
    s = (y[Y_IA] + y[Y_IB] + y[Y_IC]) / n
    for k in range(3):
        if conn[k]:
            y[Y_IA + k] -= s


@njit(cache=True, error_model="numpy")
def _advance_fixed(y, p, env, up, lo, duration, h_max, ws, conn):
    """Integrate ``duration`` [s] with switch states/duties ``up``, ``lo`` held constant.

    ``ws`` is a (7, NWORK) work array, ``conn`` a bool work array of 3.
    """
    n = int(math.ceil(duration / h_max - 1e-9))
    if n < 1:
        n = 1
    h = duration / n
    a = ws[6, 0:3]
    y1 = ws[0]
    k1 = ws[1]
    k2 = ws[2]
    k3 = ws[3]
    k4 = ws[4]
    tmp = ws[5]
    mech = ws[6, 3:3 + NMECH]
    vdc = env[ENV_VDC]
    n_state = Y_EXTRA + _n_extra(p)
    for _ in range(n):
        left = h
        for _split in range(4):
            n_conn = _conduction(y, p, up, lo, vdc, p[P_POLES] * y[Y_THETA], y[Y_W], a, conn)
            _rk4(y, p, env, a, conn, n_conn, left, y1, k1, k2, k3, k4, tmp, mech)
            # a freewheeling current that reaches zero inside the step: split the step there
            crossed = -1
            frac = 1.0
            for k in range(3):
                s_on = up[k] + lo[k]
                if s_on > 1.0 + 1e-12:
                    s_on = 0.0
                if conn[k] and s_on < 1.0:
                    i0 = y[Y_IA + k]
                    i1 = y1[Y_IA + k]
                    if i0 != 0.0 and (i1 == 0.0 or (i0 > 0.0) != (i1 > 0.0)):
                        f = i0 / (i0 - i1)
                        if f < frac:
                            frac = f
                            crossed = k
            done = left
            if crossed >= 0:
                done = left * frac
                if done > 0.0:
                    _rk4(y, p, env, a, conn, n_conn, done, y1, k1, k2, k3, k4, tmp, mech)
                y1[Y_IA + crossed] = 0.0
                conn[crossed] = False
            _project_currents(y1, conn)
            for i in range(n_state):
                y[i] = y1[i]
            y[Y_FZ_MEMO] = mech[M_FZF]
            left -= done
            if crossed < 0 or left <= 0.0:
                break


@njit(cache=True, error_model="numpy")
def advance(y, p, env, gates, t0, duration):
    """Advance the plant state ``y`` in place from ``t0`` by ``duration`` [s] under ``gates``.

    ``gates`` = [S1, S2, S3, S1', S2', S3'] duties in [0, 1]. With the averaged
    inverter the duties act as averaged leg states; with the switching
    inverter a centre-aligned carrier at ``pwm_frequency`` turns them into
    on/off switch states and the step is split at every switching instant.
    """
    advance_work(y, p, env, gates, t0, duration, np.empty(3), np.empty(3), np.empty((7, NWORK)),
                 np.zeros(3, dtype=np.bool_))


@njit(cache=True, error_model="numpy")
def advance_work(y, p, env, gates, t0, duration, up, lo, ws, conn):
    """:func:`advance` with its work arrays given (loops allocate them once): ``up``, ``lo``
    (3 values), ``ws`` (7 x NWORK) and ``conn`` (3 booleans); their contents do not matter."""
    h_max = p[P_STEP]
    if p[P_INVERTER] == INVERTER_AVERAGED:
        for k in range(3):
            up[k] = gates[k]
            lo[k] = gates[3 + k]
        _advance_fixed(y, p, env, up, lo, duration, h_max, ws, conn)
        return
    tp = 1.0 / p[P_FPWM]
    h_sw = min(h_max, tp / 20.0)
    t_end = t0 + duration
    # switching instants of every leg in every carrier period overlapping [t0, t_end]
    first = math.floor(t0 / tp + 1e-9)
    last = math.ceil(t_end / tp - 1e-9)
    n_per = int(last - first)
    if n_per < 1:
        n_per = 1
    ev = np.empty(n_per * 13 + 2)
    m = 0
    for j in range(n_per):
        base = (first + j) * tp
        ev[m] = base
        m += 1
        for k in range(3):
            du = gates[k]
            dl = gates[3 + k]
            ev[m] = base + 0.5 * dl * tp
            ev[m + 1] = base + 0.5 * (1.0 - du) * tp
            ev[m + 2] = base + 0.5 * (1.0 + du) * tp
            ev[m + 3] = base + tp - 0.5 * dl * tp
            m += 4
    ev[m] = t0
    ev[m + 1] = t_end
    m += 2
    times = np.sort(ev[:m])
    t = t0
    for i in range(m):
        te = times[i]
        if te <= t + 1e-13 or te > t_end + 1e-13:
            continue
        if te > t_end:
            te = t_end
        mid = 0.5 * (t + te)
        tau = mid / tp - math.floor(mid / tp)
        carrier = abs(2.0 * tau - 1.0)
        for k in range(3):
            du = gates[k]
            dl = gates[3 + k]
            up[k] = 1.0 if carrier < du else 0.0
            lo[k] = 1.0 if carrier > 1.0 - dl else 0.0
        _advance_fixed(y, p, env, up, lo, te - t, h_sw, ws, conn)
        t = te
        if t >= t_end:
            break


@njit(cache=True, error_model="numpy")
def advance_checked(y, p, env, gates, t0, duration, s1, s2, s3, s1n, s2n, s3n):
    """:func:`advance` under the six duties [S1, S2, S3, S1', S2', S3'] if they are safe, then the
    Hall code the sensors see at the new state (one call per tick for the plant node).

    Returns -1 if a duty is outside [0, 1] or not finite and -2 for shoot-through (upper +
    lower duty > 1 on a leg); then ``y`` is unchanged. ``gates`` (6 values) receives the duties.
    """
    if not (0.0 <= s1 <= 1.0 and 0.0 <= s2 <= 1.0 and 0.0 <= s3 <= 1.0
            and 0.0 <= s1n <= 1.0 and 0.0 <= s2n <= 1.0 and 0.0 <= s3n <= 1.0):
        return -1
    if s1 + s1n > 1.0 + 1e-12 or s2 + s2n > 1.0 + 1e-12 or s3 + s3n > 1.0 + 1e-12:
        return -2
    gates[0] = s1
    gates[1] = s2
    gates[2] = s3
    gates[3] = s1n
    gates[4] = s2n
    gates[5] = s3n
    advance(y, p, env, gates, t0, duration)
    return sensor_hall(y, p)


@njit(cache=True, error_model="numpy")
def evaluate(y, p, env, aux):
    """Fill ``aux`` (contract.PLANT_STATE order, NAUX values) from the state ``y``.

    dc_current and dc_power are left for the caller (they are tick averages).
    Layout three_wheeler: ``aux`` has NAUX_3W values, the common ones for the
    driven rear axle (slip: mean of the rear wheels, tire_force, normal_load_rear
    and rolling_force_rear: axle totals, wheel_speed: the carrier = mean rear
    wheel speed, motor_torque: referred to the carrier, G*Te, so that
    motor_torque*wheel_speed is the motor's mechanical power as in the other
    layouts), then THREE_WHEELER_AUX (motor_shaft_torque is Te itself).
    """
    # compiled code does not check bounds: refuse a short output array
    if aux.shape[0] < (NAUX_3W if p[P_LAYOUT] == LAYOUT_THREE_WHEELER else NAUX) or y.shape[0] < NY:
        raise ValueError("evaluate: aux must hold NAUX (NAUX_3W for three_wheeler) values and y NY")
    theta_e = p[P_POLES] * y[Y_THETA]
    w = y[Y_W]
    ke = p[P_KE]
    f0, f1, f2 = phase_shapes(theta_e)
    te = p[P_KT] * (f0 * y[Y_IA] + f1 * y[Y_IB] + f2 * y[Y_IC])
    mech = np.zeros(NMECH)
    _mechanics(y, p, env, te, mech)
    code = hall_code(theta_e, p[P_HALL_OFFSET])
    aux[0] = mech[2]
    aux[1] = mech[3]
    aux[2] = mech[4]
    aux[3] = mech[5]
    aux[4] = ke * w * f0
    aux[5] = ke * w * f1
    aux[6] = ke * w * f2
    aux[7] = aux[4] - aux[5]
    aux[8] = mech[6]
    aux[9] = mech[7]
    aux[10] = mech[8]
    aux[11] = env[ENV_SLOPE]
    aux[12] = te
    aux[13] = pair_current(code, y[Y_IA], y[Y_IB], y[Y_IC])
    aux[14] = w
    aux[15] = y[Y_V]
    aux[16] = y[Y_X]
    aux[17] = 0.0
    aux[18] = 0.0
    aux[19] = env[ENV_WIND]
    aux[20] = env[ENV_PEAK_MU]
    aux[21] = mech[1]
    if p[P_LAYOUT] == LAYOUT_THREE_WHEELER:
        gear = p[P_GEAR]
        r = p[P_R]
        aux[NAUX] = gear * w
        aux[NAUX + 1] = te / gear
        speeds = (y[Y_WF], w - y[Y_WD], w + y[Y_WD])
        loads = (mech[M_FZF], 0.5 * mech[M_FZR], 0.5 * mech[M_FZR])
        forces = (mech[M_FXF], mech[M_FXL], mech[M_FXR])
        slips = (mech[M_SLIPF], mech[M_SLIPL], mech[M_SLIPR])
        rolling = (mech[M_MRRF], mech[M_MRRL], mech[M_MRRR])
        j = NAUX + 2
        for k in range(3):
            if k > 0:
                aux[j] = loads[k]
                j += 1
            aux[j] = forces[k]
            aux[j + 1] = slips[k]
            aux[j + 2] = speeds[k]
            aux[j + 3] = speeds[k] * (30.0 / math.pi)
            aux[j + 4] = rolling[k] / r
            j += 5


@njit(cache=True, error_model="numpy")
def sensor_hall(y, p):
    """Hall code seen by the sensors at state ``y``."""
    return hall_code(p[P_POLES] * y[Y_THETA], p[P_HALL_OFFSET])
