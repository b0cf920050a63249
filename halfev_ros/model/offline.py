# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Compiled inner loops of the offline runner: the cascade per tick, and per speed-loop tick.

The cascade of docs/model.md sec. 5: per speed-loop tick the plant_state row and the
speed PI, per current-loop tick the Hall code, the current PI, the commutation decoder
(``decode_gates``, or ``overlap_gates`` on the measured currents with
``commutation.overlap``) and one plant integration over the tick (sec. 2, 8).

The ROS nodes run the same compiled functions (``sensor_hall``,
``current_pi_sample``, ``decode_gates`` / ``overlap_gates``, ``advance``,
``speed_pi_sample``, ``speed_tick_values``) on the values they receive, in the same
order, so the graph in lockstep reproduces these loops bit for bit.
"""

import math

import numpy as np

from halfev_ros.model.control.commutation import decode_gates, overlap_gates
from halfev_ros.model.control.pi import current_pi_sample
from halfev_ros.model.control.speed import speed_pi_demand, speed_pi_sample, speed_pi_settle
from halfev_ros.model.control.traction import traction_sample
from halfev_ros.model.jit import njit
from halfev_ros.model.plant.kernel import advance_work, evaluate, sensor_hall
from halfev_ros.model.plant.layout import (
    AUX_DC_CURRENT,
    AUX_DC_POWER,
    AUX_FZ_FRONT,
    AUX_MOTOR_TORQUE_MEAN,
    AUX_SLIP,
    AUX_TIRE_FORCE,
    E_DC,
    ENV_VDC,
    N_PHASES,
    N_PHYSICAL,
    N_WS_ROWS,
    NWORK,
    Y_IA,
    Y_IB,
    Y_IC,
    Y_TORQUE_INT,
    Y_TORQUE_MARK,
    Y_V,
    Y_W,
)

N_GATES = 2 * N_PHASES


@njit(cache=True, error_model="numpy")
def run_current_ticks(y, p, env, pi_state, pi_p, current_ref, k0, n, period_ns,
                      rec_hall, rec_currents, rec_duty, rec_gates, rec_offset, record,
                      op=None, os=None):
    """Run ``n`` current-loop ticks from tick ``k0`` at a fixed pair-current reference [A].

    With ``record`` the Hall code, the phase currents published at the start
    of each tick, the command u and the gates are written at
    ``rec_offset + j``. With ``op`` and ``os`` (the ``OP_*`` parameters and ``OS_*``
    state of ``commutation.overlap_gates``) the commutation is the overlap law's.
    """
    gates = np.empty(N_GATES)
    up = np.empty(N_PHASES)
    lo = np.empty(N_PHASES)
    ws = np.empty((N_WS_ROWS, NWORK))
    conn = np.zeros(N_PHASES, dtype=np.bool_)
    _current_ticks(y, p, env, pi_state, pi_p, current_ref, k0, n, period_ns, rec_hall,
                   rec_currents, rec_duty, rec_gates, rec_offset, record, gates, up, lo, ws, conn,
                   op, os)


@njit(cache=True, error_model="numpy", inline="always")
def _current_ticks(y, p, env, pi_state, pi_p, current_ref, k0, n, period_ns, rec_hall,
                   rec_currents, rec_duty, rec_gates, rec_offset, record, gates, up, lo, ws, conn,
                   op, os):
    dt = period_ns / 1e9
    for j in range(n):
        k = k0 + j
        code = sensor_hall(y, p)
        u = current_pi_sample(pi_state, pi_p, code, y[Y_IA], y[Y_IB], y[Y_IC], current_ref)
        if op is None:   # (resolved at compile time: one specialisation each)
            decode_gates(code, u, gates)
        else:   # the measured currents are the plant's (no sensor fault on this path)
            overlap_gates(code, u, y[Y_IA], y[Y_IB], y[Y_IC], gates, op, os)
        if record:
            m = rec_offset + j
            rec_hall[m] = code
            for i in range(N_PHASES):
                rec_currents[m, i] = y[Y_IA + i]
            rec_duty[m] = u
            for i in range(N_GATES):
                rec_gates[m, i] = gates[i]
        advance_work(y, p, env, gates, (k * period_ns) / 1e9, dt, up, lo, ws, conn)


@njit(cache=True, error_model="numpy")
def speed_tick_values(y, p, env, aux, t_ns, mark_t, mark_e):
    """plant_state values at sim time ``t_ns`` [ns] into ``aux`` (see
    ``system.Plant.state_values``).

    dc_current, dc_power and motor_torque_mean are averages since the previous call, from
    the integrated DC energy and torque integral (docs/model.md sec. 8); ``mark_t[0]`` [ns]
    and ``mark_e[0]`` [J] hold the previous call's time and energy, the state's
    ``Y_TORQUE_MARK`` its torque integral; all are advanced here. At the first call (no
    period yet) dc_current and dc_power are 0 and motor_torque_mean the instantaneous torque.
    """
    evaluate(y, p, env, aux)
    span = (t_ns - mark_t[0]) / 1e9
    e_dc = y[E_DC]
    if span > 0:
        p_dc = (e_dc - mark_e[0]) / span
        aux[AUX_DC_POWER] = p_dc
        aux[AUX_DC_CURRENT] = p_dc / env[ENV_VDC]
        aux[AUX_MOTOR_TORQUE_MEAN] = (y[Y_TORQUE_INT] - y[Y_TORQUE_MARK]) / span
    mark_e[0] = e_dc
    y[Y_TORQUE_MARK] = y[Y_TORQUE_INT]
    mark_t[0] = t_ns


@njit(cache=True, error_model="numpy")
def state_in_bounds(y, radius, max_current, max_speed):
    """The test of ``faults.check_state``: finite state, currents and speeds within bounds."""
    for k in range(N_PHYSICAL):
        v = y[k]
        if not -math.inf < v < math.inf:
            return False
    for k in range(N_PHASES):
        if abs(y[Y_IA + k]) > max_current:
            return False
    return not (abs(y[Y_W]) * radius > max_speed or abs(y[Y_V]) > max_speed)


@njit(cache=True, error_model="numpy")
def run_speed_ticks(y, p, env, aux, mark_t, mark_e, spi_state, spi_p, sp, ss, tc, tci_state,
                    tci_p, tp, cpi_state, cpi_p, v_ref, radius, j0, j1, ratio, period_ns, state,
                    iref, tref, rec_hall, rec_currents, rec_duty, rec_gates, record, max_current,
                    max_speed, op=None, os=None):
    """Speed-loop ticks ``j0`` .. ``j1 - 1`` in one environment: per speed tick the plant_state
    row ``state[j]``, the speed loop (``speed.speed_pi_sample`` with its vectors ``sp``,
    ``ss``) on ``v_ref[j]`` [m/s] (current reference into ``iref[j]``) and ``ratio``
    current-loop ticks. With ``tc`` the traction control (``traction.traction_sample``
    with its vectors ``tci_state``, ``tci_p``, ``tp``) limits the reference (into
    ``tref[j]``) before the current loop. With ``op`` and ``os`` (None: the six-step
    decoder) the commutation is ``commutation.overlap_gates`` with these parameters and
    state.

    :returns: -1, or the first speed tick after whose current ticks the state left its bounds
        (:func:`state_in_bounds`; the caller reports it).
    """
    gates = np.empty(N_GATES)
    up = np.empty(N_PHASES)
    lo = np.empty(N_PHASES)
    ws = np.empty((N_WS_ROWS, NWORK))
    conn = np.zeros(N_PHASES, dtype=np.bool_)
    for j in range(j0, j1):
        k0 = j * ratio
        speed_tick_values(y, p, env, aux, k0 * period_ns, mark_t, mark_e)
        for i in range(aux.shape[0]):
            state[j, i] = aux[i]
        if tc:   # the speed PI integrates what traction control passed
            i_ref = speed_pi_demand(spi_state, spi_p, sp, ss, v_ref[j], y[Y_W], y[Y_V])
            iref[j] = i_ref
            i_ref = traction_sample(tci_state, tci_p, tp, i_ref, y[Y_W], y[Y_V], aux[AUX_SLIP],
                                    aux[AUX_TIRE_FORCE], aux[AUX_FZ_FRONT])
            tref[j] = i_ref
            speed_pi_settle(spi_state, spi_p, sp, ss, i_ref)
        else:
            i_ref = speed_pi_sample(spi_state, spi_p, sp, ss, v_ref[j], y[Y_W], y[Y_V])
            iref[j] = i_ref
        _current_ticks(y, p, env, cpi_state, cpi_p, i_ref, k0, ratio, period_ns, rec_hall,
                       rec_currents, rec_duty, rec_gates, k0 if record else 0, record, gates, up,
                       lo, ws, conn, op, os)
        if not state_in_bounds(y, radius, max_current, max_speed):
            return j
    return -1
