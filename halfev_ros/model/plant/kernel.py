# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The plant kernel: inverter + BLDC motor + wheel/tire + chassis, integrated per control tick.

The vectors are laid out in :mod:`.layout` (their names stay importable from here,
``K.NY``, ``K.Y_W``, ...). Per step the inverter sets which phases conduct, the star
point follows from the connected set, a freewheeling current that reaches zero splits
the step, and ``ia + ib + ic`` is projected back to zero after every step. Integration
is classical RK4 with a fixed step (split at the carrier events with the switching
inverter); scheme ``rk4_midpoint_forces`` (default) holds the road forces of the second
stage over the step. No fast-math: every float operation keeps its order, so runs are
deterministic. Equations, schemes and compilation notes: docs/model.md sec. 1-2, 8 and
docs/modules.md, "kernel.py".
"""

import math

import numpy as np

from halfev_ros.model.control.commutation import hall_code, pair_current
from halfev_ros.model.jit import njit, njit_borrowing
from halfev_ros.model.plant.chassis import half_ev_held_rates, half_ev_mechanics
from halfev_ros.model.plant.drivetrain import (
    three_wheeler_held_rates,
    three_wheeler_mechanics,
    three_wheeler_outputs,
    three_wheeler_rates,
)
from halfev_ros.model.plant.inverter import (
    SHOOT_THROUGH_MARGIN,
    carrier_switch_states,
    conduction,
    first_zero_crossing,
    pwm_events,
)
from halfev_ros.model.plant.layout import (
    AUX_ACCELERATION,
    AUX_DC_CURRENT,
    AUX_DC_POWER,
    AUX_DRAG,
    AUX_EMF_A,
    AUX_EMF_AB,
    AUX_EMF_B,
    AUX_EMF_C,
    AUX_FZ_FRONT,
    AUX_FZ_REAR,
    AUX_LIFT,
    AUX_MOTOR_TORQUE,
    AUX_MOTOR_TORQUE_MEAN,
    AUX_PAIR_CURRENT,
    AUX_PEAK_MU,
    AUX_POSITION,
    AUX_ROLLING_REAR,
    AUX_SLIP,
    AUX_SLOPE,
    AUX_TIRE_FORCE,
    AUX_VEHICLE_SPEED,
    AUX_WHEEL_SPEED,
    AUX_WIND,
    E_AERO,
    E_COPPER,
    E_DC,
    E_DRAWN,
    E_LOAD,
    E_POTENTIAL,
    E_REGEN,
    E_ROLL_FRONT,
    E_ROLL_REAR,
    E_SLIP,
    E_VISCOUS,
    ENERGY_NAMES,
    ENV_LOAD_TORQUE,
    ENV_PEAK_MU,
    ENV_SIN_SLOPE,
    ENV_SLOPE,
    ENV_VDC,
    ENV_WIND,
    INVERTER_AVERAGED,
    LAYOUT_HALF_EV,
    LAYOUT_MOTOR_BENCH,
    LAYOUT_THREE_WHEELER,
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
    N_EXTRA,
    N_MECH_HALF_EV,
    N_PHASES,
    N_PHYSICAL,
    N_WS_ROWS,
    NAUX,
    NAUX_3W,
    NMECH,
    NWORK,
    NY,
    P_B,
    P_FPWM,
    P_G,
    P_HALL_OFFSET,
    P_INVERTER,
    P_J,
    P_KE,
    P_KT,
    P_LAYOUT,
    P_LC,
    P_MASS,
    P_POLES,
    P_R,
    P_RS,
    P_SCHEME,
    P_STEP,
    SCHEME_MIDPOINT_FORCES,
    SCHEME_RK4,
    WS_K1,
    WS_K2,
    WS_K3,
    WS_K4,
    WS_MECH,
    WS_STEP,
    WS_TMP,
    WS_Y1,
    Y_EXTRA,
    Y_FZ_MEMO,
    Y_HELD,
    Y_HELD_VALID,
    Y_IA,
    Y_IB,
    Y_IC,
    Y_THETA,
    Y_TORQUE_INT,
    Y_V,
    Y_W,
    Y_X,
)
from halfev_ros.model.plant.motor import phase_shapes

# The kernel's API: its functions and the state layout its callers index (see :mod:`.layout`).
__all__ = ("advance", "advance_work", "advance_checked", "evaluate", "sensor_hall",
           "E_DC", "ENERGY_NAMES", "ENV_VDC", "NY", "Y_IA", "Y_IB", "Y_IC", "Y_THETA", "Y_V",
           "Y_W", "Y_X")


@njit(cache=True, error_model="numpy", inline="always")
def _mechanics(y, p, env, te, out):
    """Mechanical derivatives and road forces into ``out`` (``M_*`` layout) for the layout
    in ``p``; ``te`` [N m] is the motor torque (carrier-referred for the three-wheeler)."""
    if p[P_LAYOUT] == LAYOUT_MOTOR_BENCH:
        out[M_DW] = (te - env[ENV_LOAD_TORQUE] - p[P_B] * y[Y_W]) / p[P_J]
        for i in range(M_DV, N_MECH_HALF_EV):
            out[i] = 0.0
        return
    if p[P_LAYOUT] == LAYOUT_THREE_WHEELER:
        three_wheeler_mechanics(y, p, env, te, out)
        return
    half_ev_mechanics(y, p, env, te, out)


@njit(cache=True, error_model="numpy")
def _current_rates(y, p, vdc, e0, e1, e2, a, conn, n_conn, dy):
    """di_k/dt [A/s] of the three phases into ``dy`` for the back-EMFs ``e0..e2`` [V] and the
    conduction pattern (``a``, ``conn``, ``n_conn``), docs/model.md sec. 2::

        v_n = sum_{k in C} (a_k*Vdc - e_k)/|C|,  Lc*di_k/dt = a_k*Vdc - Rs*i_k - e_k - v_n

    a floating phase keeps its (zero) current."""
    rs = p[P_RS]
    lc = p[P_LC]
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


@njit(cache=True, error_model="numpy")
def _power_rates(y, p, env, a, conn, dy, mech):
    """Rates [W] of the energy integrals ``E_*`` (docs/model.md sec. 9): DC-link power
    ``Vdc*i_dc`` with ``i_dc = sum_k a_k*i_k`` over the connected phases (upper switches and
    upper diodes; split into drawn and regenerated), copper ``Rs*sum i_k^2``, viscous
    ``B*w^2``, aero ``Faex*Vv``, rolling, tire slip ``Ftx*(r*w - Vv)``, potential and load."""
    vdc = env[ENV_VDC]
    rs = p[P_RS]
    w = y[Y_W]
    v = y[Y_V]
    ia = y[Y_IA]
    ib = y[Y_IB]
    ic = y[Y_IC]
    layout = p[P_LAYOUT]
    pdc = vdc * (a[0] * ia * conn[0] + a[1] * ib * conn[1] + a[2] * ic * conn[2])
    dy[E_DC] = pdc
    dy[E_COPPER] = rs * (ia * ia + ib * ib + ic * ic)
    dy[E_VISCOUS] = p[P_B] * w * w
    dy[E_AERO] = mech[M_DRAG] * v
    dy[E_ROLL_FRONT] = mech[M_MRR] * w
    dy[E_ROLL_REAR] = mech[M_FRR] * v
    dy[E_SLIP] = mech[M_FTX] * (p[P_R] * w - v)
    dy[E_POTENTIAL] = (p[P_MASS] * p[P_G] * env[ENV_SIN_SLOPE] * v if layout == LAYOUT_HALF_EV
                       else 0.0)
    dy[Y_FZ_MEMO] = 0.0
    dy[E_LOAD] = env[ENV_LOAD_TORQUE] * w if layout == LAYOUT_MOTOR_BENCH else 0.0
    dy[E_REGEN] = -pdc if pdc < 0.0 else 0.0
    dy[E_DRAWN] = pdc if pdc > 0.0 else 0.0


@njit(cache=True, error_model="numpy", inline="always")
def _rhs(y, p, env, a, conn, n_conn, dy, mech, full, energy):
    """dY/dt for a fixed conduction pattern (``a``, ``conn``): phase currents (sec. 2), motor
    torque ``Te = Kt*sum_k F_k*i_k`` (sec. 1), the layout's mechanics, the energy rates.

    With ``full`` the road forces (tire, load transfer, aero, rolling) are
    evaluated into ``mech``; otherwise the values already in ``mech`` are used. Without
    ``energy`` the energy rates are left out (a predictor stage). Returns Te [N m].
    """
    vdc = env[ENV_VDC]
    theta_e = p[P_POLES] * y[Y_THETA]
    w = y[Y_W]
    ke = p[P_KE]
    f0, f1, f2 = phase_shapes(theta_e)
    _current_rates(y, p, vdc, ke * w * f0, ke * w * f1, ke * w * f2, a, conn, n_conn, dy)
    te = p[P_KT] * (f0 * y[Y_IA] + f1 * y[Y_IB] + f2 * y[Y_IC])
    _motion_rates(y, p, env, a, conn, dy, mech, full, energy, te)
    return te


@njit(cache=True, error_model="numpy", inline="always")
def _motion_rates(y, p, env, a, conn, dy, mech, full, energy, te):
    """The part of dY/dt after the currents: mechanics under the motor torque ``te`` [N m]
    (road forces evaluated into ``mech`` with ``full``, else held), angle, distance,
    torque integral and energy rates."""
    layout = p[P_LAYOUT]
    if full or layout == LAYOUT_MOTOR_BENCH:
        _mechanics(y, p, env, te, mech)
        dy[Y_W] = mech[M_DW]
        dy[Y_V] = mech[M_DV]
    elif layout == LAYOUT_HALF_EV:
        half_ev_held_rates(y, p, env, te, mech, dy)
    else:
        three_wheeler_held_rates(y, p, te, mech, dy)
    dy[Y_THETA] = y[Y_W]
    dy[Y_X] = y[Y_V]
    dy[Y_TORQUE_INT] = te
    if energy:
        _power_rates(y, p, env, a, conn, dy, mech)
    if layout == LAYOUT_THREE_WHEELER:
        three_wheeler_rates(y, p, env, mech, dy)


@njit(cache=True, error_model="numpy", inline="always")
def _n_extra(p):
    """Number of states after the energy integrals that this layout integrates."""
    return N_EXTRA if p[P_LAYOUT] == LAYOUT_THREE_WHEELER else 0


@njit(cache=True, error_model="numpy", inline="always")
def _n_mech(p):
    """Number of ``M_*`` work values this layout's mechanics fill."""
    return NMECH if p[P_LAYOUT] == LAYOUT_THREE_WHEELER else N_MECH_HALF_EV


@njit(cache=True, error_model="numpy", inline="always")
def _stage(y, h, k, tmp, n_extra):
    """tmp = y + h*k on the physical and the layout's extra states (the energy integrals do
    not feed back, so stages need no more)."""
    for i in range(N_PHYSICAL):
        tmp[i] = y[i] + h * k[i]
    for i in range(Y_EXTRA, Y_EXTRA + n_extra):
        tmp[i] = y[i] + h * k[i]


@njit_borrowing(cache=True, error_model="numpy")
def _rk4(y, p, env, a, conn, n_conn, h, out, stages, mech):
    """One classical RK4 step of ``h`` [s] into ``out``; ``stages`` holds the work vectors
    (k1, k2, k3, k4, tmp). Scheme ``rk4_step_forces`` evaluates
    the road forces at the first stage only and holds them over the step; scheme
    ``rk4_midpoint_forces`` evaluates them at the second stage (module docstring)."""
    k1, k2, k3, k4, tmp = stages
    scheme = p[P_SCHEME]
    full = scheme == SCHEME_RK4
    n_extra = _n_extra(p)
    midpoint = scheme == SCHEME_MIDPOINT_FORCES and p[P_LAYOUT] != LAYOUT_MOTOR_BENCH
    predicted = midpoint and y[Y_HELD_VALID] == 1.0
    if predicted:
        # the previous step's midpoint forces predict this step's midpoint state
        for i in range(_n_mech(p)):
            mech[i] = y[Y_HELD + i]
    # a predicted k1 only places the midpoint state: its energy rates are formed below
    te1 = _rhs(y, p, env, a, conn, n_conn, k1, mech, not predicted, not predicted)
    _stage(y, 0.5 * h, k1, tmp, n_extra)
    tmp[Y_FZ_MEMO] = y[Y_FZ_MEMO]
    _rhs(tmp, p, env, a, conn, n_conn, k2, mech, full or midpoint, True)
    if midpoint:
        # all four stages use the midpoint forces: their integral over the step is then
        # second order (the midpoint rule)
        _motion_rates(y, p, env, a, conn, k1, mech, False, True, te1)
    _stage(y, 0.5 * h, k2, tmp, n_extra)
    _rhs(tmp, p, env, a, conn, n_conn, k3, mech, full, True)
    _stage(y, h, k3, tmp, n_extra)
    _rhs(tmp, p, env, a, conn, n_conn, k4, mech, full, True)
    for i in range(Y_EXTRA + n_extra):
        out[i] = y[i] + (h / 6.0) * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    out[Y_TORQUE_INT] = y[Y_TORQUE_INT] + (h / 6.0) * (
        k1[Y_TORQUE_INT] + 2.0 * k2[Y_TORQUE_INT] + 2.0 * k3[Y_TORQUE_INT] + k4[Y_TORQUE_INT])


@njit(cache=True, error_model="numpy", inline="always")
def _project_currents(y, conn):
    """Remove the rounding residue of ia + ib + ic from the connected phases."""
    n = 0
    for k in range(N_PHASES):
        if conn[k]:
            n += 1
    if n == 0:
        return
    s = (y[Y_IA] + y[Y_IB] + y[Y_IC]) / n
    for k in range(N_PHASES):
        if conn[k]:
            y[Y_IA + k] -= s


# EMF kinks closer than this fraction of a step to its ends are not split at.
KINK_MARGIN = 1e-3
# Kinks split at per integration step at most, so that a step always ends its time.
MAX_KINKS = 2
SECTOR = math.pi / 3.0   # the phase EMFs kink every 60 electrical degrees (motor.trapezoid)
INV_SECTOR = 1.0 / SECTOR


@njit(cache=True, error_model="numpy", inline="always")
def _kink_fraction(y, p, h):
    """Fraction of the step ``h`` [s] to the next kink of the back-EMFs at the rotor speed
    of the step's start, or 1.0 (no kink inside the step, or one within KINK_MARGIN of an
    end): RK4 keeps its order only on a smooth right-hand side."""
    rate = p[P_POLES] * y[Y_W]   # dtheta_e/dt [rad/s]
    if rate == 0.0:
        return 1.0
    theta_e = p[P_POLES] * y[Y_THETA]
    x = theta_e - SECTOR * math.floor(theta_e * INV_SECTOR)   # in [0, SECTOR] up to rounding
    dist = SECTOR - x if rate > 0.0 else x
    frac = dist / (abs(rate) * h)
    if frac <= KINK_MARGIN or frac >= 1.0 - KINK_MARGIN:
        return 1.0
    return frac


@njit_borrowing(cache=True, error_model="numpy")
def _advance_fixed(y, p, env, up, lo, duration, h_max, ws, conn):
    """Integrate ``duration`` [s] with switch states/duties ``up``, ``lo`` held constant.

    ``ws`` is a (N_WS_ROWS, NWORK) work array, ``conn`` a bool work array of 3.
    """
    n = int(math.ceil(duration / h_max - 1e-9))
    if n < 1:
        n = 1
    h = duration / n
    a = ws[WS_STEP, 0:N_PHASES]
    y1 = ws[WS_Y1]
    stages = (ws[WS_K1], ws[WS_K2], ws[WS_K3], ws[WS_K4], ws[WS_TMP])
    mech = ws[WS_STEP, WS_MECH:WS_MECH + NMECH]
    vdc = env[ENV_VDC]
    n_state = Y_EXTRA + _n_extra(p)
    for _ in range(n):
        left = h
        kinks = 0
        # a split per phase, MAX_KINKS at the EMF kinks, and the step's last piece
        for _split in range(N_PHASES + MAX_KINKS + 1):
            n_conn = conduction(y, p, up, lo, vdc, p[P_POLES] * y[Y_THETA], y[Y_W], a, conn)
            # a kink of the trapezoidal back-EMF inside the step: end the step there (beyond
            # MAX_KINKS in one step, a rotor far faster than any drive, it is integrated over)
            step = left
            if kinks < MAX_KINKS:
                step = left * _kink_fraction(y, p, left)
                if step < left:
                    kinks += 1
            _rk4(y, p, env, a, conn, n_conn, step, y1, stages, mech)
            # a freewheeling current that reaches zero inside the step: split the step there
            crossed, frac = first_zero_crossing(y, y1, up, lo, conn)
            done = step
            if crossed >= 0:
                done = step * frac
                if done > 0.0:
                    _rk4(y, p, env, a, conn, n_conn, done, y1, stages, mech)
                y1[Y_IA + crossed] = 0.0
                conn[crossed] = False
            _project_currents(y1, conn)
            for i in range(n_state):
                y[i] = y1[i]
            y[Y_TORQUE_INT] = y1[Y_TORQUE_INT]
            y[Y_FZ_MEMO] = mech[M_FZF]
            if p[P_SCHEME] == SCHEME_MIDPOINT_FORCES:
                for i in range(_n_mech(p)):
                    y[Y_HELD + i] = mech[i]
                y[Y_HELD_VALID] = 1.0
            left -= done
            if left <= KINK_MARGIN * h:
                break


@njit(cache=True, error_model="numpy")
def advance(y, p, env, gates, t0, duration):
    """Advance the plant state ``y`` in place from ``t0`` by ``duration`` [s] under ``gates``.

    ``gates`` = [S1, S2, S3, S1', S2', S3'] duties in [0, 1]. With the averaged
    inverter the duties act as averaged leg states; with the switching
    inverter a centre-aligned carrier at ``pwm_frequency`` turns them into
    on/off switch states and the step is split at every switching instant.
    """
    advance_work(y, p, env, gates, t0, duration, np.empty(N_PHASES), np.empty(N_PHASES),
                 np.empty((N_WS_ROWS, NWORK)), np.zeros(N_PHASES, dtype=np.bool_))


@njit(cache=True, error_model="numpy")
def advance_work(y, p, env, gates, t0, duration, up, lo, ws, conn):
    """:func:`advance` with its work arrays given (loops allocate them once): ``up``, ``lo``
    (3 values), ``ws`` (N_WS_ROWS x NWORK) and ``conn`` (3 booleans); their contents do not
    matter."""
    h_max = p[P_STEP]
    if p[P_INVERTER] == INVERTER_AVERAGED:
        for k in range(N_PHASES):
            up[k] = gates[k]
            lo[k] = gates[N_PHASES + k]
        _advance_fixed(y, p, env, up, lo, duration, h_max, ws, conn)
        return
    tp = 1.0 / p[P_FPWM]
    h_sw = min(h_max, tp / 20.0)
    t_end = t0 + duration
    times = pwm_events(gates, t0, t_end, tp)
    t = t0
    for i in range(times.shape[0]):
        te = times[i]
        if te <= t + 1e-13 or te > t_end + 1e-13:
            continue
        if te > t_end:
            te = t_end
        carrier_switch_states(gates, 0.5 * (t + te), tp, up, lo)
        _advance_fixed(y, p, env, up, lo, te - t, h_sw, ws, conn)
        t = te
        if t >= t_end:
            break


@njit(cache=True, error_model="numpy")
def advance_checked(y, p, env, gates, t0, duration, s1, s2, s3, s1n, s2n, s3n):
    """:func:`advance` under the six duties [S1, S2, S3, S1', S2', S3'] if they are safe, then
    the Hall code the sensors see at the new state (one call per tick for the plant node).

    Returns -1 if a duty is outside [0, 1] or not finite and -2 for shoot-through (upper +
    lower duty > 1 on a leg); then ``y`` is unchanged. ``gates`` (6 values) receives the duties.
    """
    if not (0.0 <= s1 <= 1.0 and 0.0 <= s2 <= 1.0 and 0.0 <= s3 <= 1.0
            and 0.0 <= s1n <= 1.0 and 0.0 <= s2n <= 1.0 and 0.0 <= s3n <= 1.0):
        return -1
    limit = 1.0 + SHOOT_THROUGH_MARGIN
    if s1 + s1n > limit or s2 + s2n > limit or s3 + s3n > limit:
        return -2
    gates[0] = s1
    gates[1] = s2
    gates[2] = s3
    gates[N_PHASES] = s1n
    gates[N_PHASES + 1] = s2n
    gates[N_PHASES + 2] = s3n
    advance(y, p, env, gates, t0, duration)
    return sensor_hall(y, p)


@njit(cache=True, error_model="numpy")
def evaluate(y, p, env, aux):
    """Fill ``aux`` (layout.PLANT_STATE order, NAUX values) from the state ``y``.

    dc_current, dc_power and motor_torque_mean are left for the caller (they are averages
    over the speed-loop period; motor_torque_mean is the instantaneous torque until then).
    Layout three_wheeler: ``aux`` has NAUX_3W values, the common ones for the
    driven rear axle (slip: mean of the rear wheels, tire_force, normal_load_rear
    and rolling_force_rear: axle totals, wheel_speed: the carrier = mean rear
    wheel speed, motor_torque: referred to the carrier, G*Te, so that
    motor_torque*wheel_speed is the motor's mechanical power as in the other
    layouts), then THREE_WHEELER_AUX (motor_shaft_torque is Te itself).
    """
    # compiled code does not check bounds: refuse a short output array
    three_wheeler = p[P_LAYOUT] == LAYOUT_THREE_WHEELER
    if aux.shape[0] < (NAUX_3W if three_wheeler else NAUX) or y.shape[0] < NY:
        raise ValueError(
            "evaluate: aux must hold NAUX (NAUX_3W for three_wheeler) values and y NY")
    theta_e = p[P_POLES] * y[Y_THETA]
    w = y[Y_W]
    ke = p[P_KE]
    f0, f1, f2 = phase_shapes(theta_e)
    te = p[P_KT] * (f0 * y[Y_IA] + f1 * y[Y_IB] + f2 * y[Y_IC])
    mech = np.zeros(NMECH)
    _mechanics(y, p, env, te, mech)
    code = hall_code(theta_e, p[P_HALL_OFFSET])
    aux[AUX_SLIP] = mech[M_SLIP]
    aux[AUX_TIRE_FORCE] = mech[M_FTX]
    aux[AUX_FZ_FRONT] = mech[M_FZF]
    aux[AUX_FZ_REAR] = mech[M_FZR]
    aux[AUX_EMF_A] = ke * w * f0
    aux[AUX_EMF_B] = ke * w * f1
    aux[AUX_EMF_C] = ke * w * f2
    aux[AUX_EMF_AB] = aux[AUX_EMF_A] - aux[AUX_EMF_B]
    aux[AUX_DRAG] = mech[M_DRAG]
    aux[AUX_LIFT] = mech[M_LIFT]
    aux[AUX_ROLLING_REAR] = mech[M_FRR]
    aux[AUX_SLOPE] = env[ENV_SLOPE]
    aux[AUX_MOTOR_TORQUE] = te
    aux[AUX_PAIR_CURRENT] = pair_current(code, y[Y_IA], y[Y_IB], y[Y_IC])
    aux[AUX_WHEEL_SPEED] = w
    aux[AUX_VEHICLE_SPEED] = y[Y_V]
    aux[AUX_POSITION] = y[Y_X]
    aux[AUX_DC_CURRENT] = 0.0
    aux[AUX_DC_POWER] = 0.0
    aux[AUX_WIND] = env[ENV_WIND]
    aux[AUX_PEAK_MU] = env[ENV_PEAK_MU]
    aux[AUX_ACCELERATION] = mech[M_DV]
    aux[AUX_MOTOR_TORQUE_MEAN] = te   # no period yet: the caller replaces it by the mean
    if three_wheeler:
        three_wheeler_outputs(y, p, te, mech, aux)


@njit(cache=True, error_model="numpy")
def sensor_hall(y, p):
    """Hall code seen by the sensors at state ``y``."""
    return hall_code(p[P_POLES] * y[Y_THETA], p[P_HALL_OFFSET])
