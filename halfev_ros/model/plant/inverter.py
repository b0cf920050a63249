# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Three-leg inverter with freewheel diodes: which phases conduct, at which terminal voltage.

Each leg k has an upper and a lower switch duty ``up_k``, ``lo_k`` (averaged inverter) or
on/off state (switching inverter) (docs/model.md sec. 2). Over the time both are off the
freewheel diodes set the terminal: 0 V while ``i_k > 0`` (lower diode), ``Vdc`` while
``i_k < 0`` (upper diode). The terminal voltage of a connected phase is ``a_k*Vdc`` with
``a_k`` the fraction of time its upper device (switch or diode) conducts. A fully
switched-off phase with zero current floats (``di_k/dt = 0``, terminal at ``v_n + e_k``)
until its terminal would leave the DC rails [0, Vdc], when a diode starts to conduct.

The switching inverter compares each duty with a centre-aligned triangular carrier of
period ``1/f_pwm`` (peak at t = 0, upper switch on while carrier < duty, lower switch on
while carrier > 1 - duty); :func:`pwm_events` lists the instants where a switch changes.
"""

import math

import numpy as np

from halfev_ros.model.jit import njit, njit_borrowing
from halfev_ros.model.plant.layout import N_PHASES, P_KE, Y_IA
from halfev_ros.model.plant.motor import phase_shapes

# upper + lower duty of a leg may exceed 1 by rounding only: above 1 + this it is
# shoot-through (the plant opens the leg, the plant node and a law's check refuse the gates)
SHOOT_THROUGH_MARGIN = 1e-12
EVENTS_PER_PERIOD = 1 + 4 * N_PHASES   # carrier start, then 4 switching instants per leg
N_GATES = 2 * N_PHASES                 # [S1, S2, S3, S1', S2', S3']: upper then lower switches


def gates_problem(d):
    """None when the six duties ``d`` [S1, S2, S3, S1', S2', S3'] are safe, else what is
    wrong with them in words: their number, a duty not finite or outside [0, 1], or
    shoot-through (upper + lower duty > 1 + :data:`SHOOT_THROUGH_MARGIN` on a leg).
    Plain Python: one call per tick in the plant node."""
    if len(d) != N_GATES:
        return f"expected {N_GATES} duties, got {len(d)}"
    if sum(d) * 0.0 != 0.0 or min(d) < 0.0 or max(d) > 1.0:   # NaN/inf: a non-finite sum
        return f"duties must be finite and in [0, 1], got {list(d)}"
    limit = 1.0 + SHOOT_THROUGH_MARGIN
    if d[0] + d[3] > limit or d[1] + d[4] > limit or d[2] + d[5] > limit:
        return f"shoot-through (upper + lower duty > 1 on a leg) in {list(d)}"
    return None


@njit(cache=True, error_model="numpy")
def _leg_fractions(y, up, lo, a, conn):
    """Upper-conduction fraction ``a_k`` and connection of each leg from its duties and the
    sign of its current; returns the number of connected phases."""
    n = 0
    for k in range(N_PHASES):
        u = up[k]
        d = lo[k]
        if u + d > 1.0 + SHOOT_THROUGH_MARGIN:  # shoot-through is refused: the leg is opened
            u = 0.0
            d = 0.0
        off = 1.0 - u - d
        i = y[Y_IA + k]
        conn[k] = True
        if off <= 0.0:
            a[k] = u
        elif i > 0.0:
            a[k] = u            # the lower diode freewheels: terminal at 0 V
        elif i < 0.0:
            a[k] = u + off      # the upper diode freewheels: terminal at Vdc
        elif u + d > 0.0:
            a[k] = u / (u + d)
        else:
            conn[k] = False
            a[k] = 0.0
        if conn[k]:
            n += 1
    return n


@njit(cache=True, error_model="numpy")
def _rectifier_pair(f, ke_w, vdc, a, conn):
    """All legs open and no current: the diode pair across the largest back-EMF difference
    starts to conduct (the motor rectifies into the bus) once that difference exceeds Vdc.
    Returns the number of connected phases (0 or 2)."""
    kmax = 0
    kmin = 0
    for k in range(1, N_PHASES):
        if f[k] * ke_w > f[kmax] * ke_w:
            kmax = k
        if f[k] * ke_w < f[kmin] * ke_w:
            kmin = k
    if ke_w * (f[kmax] - f[kmin]) > vdc:
        conn[kmax] = True
        a[kmax] = 1.0
        conn[kmin] = True
        a[kmin] = 0.0
        return 2
    return 0


@njit(cache=True, error_model="numpy")
def _second_phase(f, ke_w, vdc, a, conn):
    """One phase connected, so no current path yet: the open phase whose terminal would leave
    the rails furthest (with v_n set by the connected one) starts to conduct through a diode.
    Returns the number of connected phases (1 or 2)."""
    c = 0
    for k in range(N_PHASES):
        if conn[k]:
            c = k
    vn = a[c] * vdc - ke_w * f[c]
    best = -1
    worst = 0.0
    best_a = 0.0
    for k in range(N_PHASES):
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
        return 2
    return 1


@njit(cache=True, error_model="numpy")
def _floating_phase(f, ke, w, vdc, a, conn):
    """Two phases connected: the floating one, at ``v_n + e_k`` with ``v_n`` the mean of the
    connected ``a_k*Vdc - e_k``, starts to conduct through a diode if it leaves the rails.
    Returns the number of connected phases (2 or 3)."""
    n = 2
    vn = 0.0
    for k in range(N_PHASES):
        if conn[k]:
            vn += a[k] * vdc - ke * w * f[k]
    vn *= 0.5
    for k in range(N_PHASES):
        if not conn[k]:
            vt = vn + ke * w * f[k]
            if vt > vdc:
                conn[k] = True
                a[k] = 1.0
                n += 1
            elif vt < 0.0:
                conn[k] = True
                a[k] = 0.0
                n += 1
    return n


@njit(cache=True, error_model="numpy", inline="always")
def conduction(y, p, up, lo, vdc, theta_e, w, a, conn):
    """Conduction pattern for the phase currents in ``y`` under the leg duties ``up``, ``lo``.

    Fills each phase's upper-conduction fraction ``a`` (terminal voltage ``a_k*Vdc``) and
    whether it is connected (``conn``); ``theta_e`` [rad] and ``w`` [rad/s] set the back-EMF
    that decides whether an open phase's diode conducts. Returns the number of connected
    phases. docs/model.md sec. 2.
    """
    n = _leg_fractions(y, up, lo, a, conn)
    if n == N_PHASES:
        return n
    f = phase_shapes(theta_e)
    if n < 2:
        ke_w = p[P_KE] * w
        if n == 0:
            n = _rectifier_pair(f, ke_w, vdc, a, conn)
        else:
            n = _second_phase(f, ke_w, vdc, a, conn)
    if n == 2:
        n = _floating_phase(f, p[P_KE], w, vdc, a, conn)
    return n


@njit_borrowing(cache=True, error_model="numpy")
def first_zero_crossing(y0, y1, up, lo, conn):
    """(phase, fraction of the step) of the first freewheeling current that reaches zero
    between the states ``y0`` and ``y1`` (linear interpolation); (-1, 1.0) if none does.

    Only a connected phase whose leg is not fully switched can freewheel.
    """
    crossed = -1
    frac = 1.0
    for k in range(N_PHASES):
        s_on = up[k] + lo[k]
        if s_on > 1.0 + SHOOT_THROUGH_MARGIN:
            s_on = 0.0
        if conn[k] and s_on < 1.0:
            i0 = y0[Y_IA + k]
            i1 = y1[Y_IA + k]
            if i0 != 0.0 and (i1 == 0.0 or (i0 > 0.0) != (i1 > 0.0)):
                f = i0 / (i0 - i1)
                if f < frac:
                    frac = f
                    crossed = k
    return crossed, frac


@njit(cache=True, error_model="numpy")
def pwm_events(gates, t0, t_end, tp):
    """Sorted switching instants [s] of every leg in every carrier period (``tp`` [s])
    overlapping [t0, t_end], with t0 and t_end; the six ``gates`` are the duties
    [S1, S2, S3, S1', S2', S3']."""
    first = math.floor(t0 / tp + 1e-9)
    last = math.ceil(t_end / tp - 1e-9)
    n_per = int(last - first)
    if n_per < 1:
        n_per = 1
    ev = np.empty(n_per * EVENTS_PER_PERIOD + 2)
    m = 0
    for j in range(n_per):
        base = (first + j) * tp
        ev[m] = base
        m += 1
        for k in range(N_PHASES):
            du = gates[k]
            dl = gates[N_PHASES + k]
            ev[m] = base + 0.5 * dl * tp
            ev[m + 1] = base + 0.5 * (1.0 - du) * tp
            ev[m + 2] = base + 0.5 * (1.0 + du) * tp
            ev[m + 3] = base + tp - 0.5 * dl * tp
            m += 4
    ev[m] = t0
    ev[m + 1] = t_end
    m += 2
    return np.sort(ev[:m])


@njit(cache=True, error_model="numpy", inline="always")
def carrier_switch_states(gates, t_mid, tp, up, lo):
    """On/off state (1.0 / 0.0) of the upper and lower switches into ``up``, ``lo`` at time
    ``t_mid`` [s] of a centre-aligned carrier of period ``tp`` [s] peaking at t = 0."""
    tau = t_mid / tp - math.floor(t_mid / tp)
    carrier = abs(2.0 * tau - 1.0)
    for k in range(N_PHASES):
        du = gates[k]
        dl = gates[N_PHASES + k]
        up[k] = 1.0 if carrier < du else 0.0
        lo[k] = 1.0 if carrier > 1.0 - dl else 0.0
