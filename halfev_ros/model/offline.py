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
order, so the graph in lockstep reproduces these loops bit for bit; both check the state
with :func:`check_state` (the compiled test and the words of what diverged).
"""

import math
from collections import namedtuple

import numpy as np

from halfev_ros.model.control.commutation import decode_gates, overlap_gates
from halfev_ros.model.control.pi import current_pi_sample
from halfev_ros.model.control.speed import speed_pi_demand, speed_pi_sample, speed_pi_settle
from halfev_ros.model.control.traction import traction_sample
from halfev_ros.model.jit import njit
from halfev_ros.model.plant.inverter import N_GATES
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

# The argument groups of the compiled entry points (numba passes a named tuple of arrays by
# reference to each array: grouping costs nothing per tick).
# The plant's kernel arrays (``system.Plant``: y, p, env, aux, dc_mark_ns, dc_mark_energy).
PlantArrays = namedtuple("PlantArrays", "y p env aux mark_t mark_e")
# A PI's state and parameter vectors (``pi.current_controller``, ``speed.SpeedLoop.pi``).
PiArrays = namedtuple("PiArrays", "state p")
# The speed loop's vectors beyond its PI (``speed.SpeedLoop``: sp, state).
SpeedArrays = namedtuple("SpeedArrays", "pi sp ss")
# Traction control (``traction.TractionControl``): on or off, its PI and its vector tp.
TractionArrays = namedtuple("TractionArrays", "enabled pi tp")
# Current-loop signals: per current tick the Hall code, phase currents [A], duty and gates,
# written only when ``record``.
CurrentRecord = namedtuple("CurrentRecord", "hall currents duty gates record")
# Per speed tick: the speed reference [m/s] (an input), the plant_state row, the speed PI's
# and the traction control's current references [A] (outputs).
SpeedRecord = namedtuple("SpeedRecord", "speed_ref state current_ref traction_ref")
# The divergence bounds (``state_in_bounds``): wheel radius [m], current [A], speed [m/s].
Bounds = namedtuple("Bounds", "radius max_current max_speed")


def plant_arrays(plant):
    """The :class:`PlantArrays` of a ``system.Plant`` (views: the calls update the plant)."""
    return PlantArrays(plant.y, plant.p, plant.env, plant.aux, plant.dc_mark_ns,
                       plant.dc_mark_energy)


@njit(cache=True, error_model="numpy")
def _work():
    """The work arrays of the current-loop ticks: gates, up, lo, ws, conn."""
    return (np.empty(N_GATES), np.empty(N_PHASES), np.empty(N_PHASES),
            np.empty((N_WS_ROWS, NWORK)), np.zeros(N_PHASES, dtype=np.bool_))


@njit(cache=True, error_model="numpy")
def run_current_ticks(plant, cpi, current_ref, k0, n, period_ns, rec, rec_offset,
                      op=None, os=None):
    """Run ``n`` current-loop ticks from tick ``k0`` at a fixed pair-current reference [A].

    ``plant`` is a :class:`PlantArrays`, ``cpi`` the current PI's :class:`PiArrays`. With
    ``rec.record`` the Hall code, the phase currents published at the start of each tick,
    the command u and the gates go to ``rec`` (a :class:`CurrentRecord`) at
    ``rec_offset + j``. With ``op`` and ``os`` (the ``OP_*`` parameters and ``OS_*`` state
    of ``commutation.overlap_gates``) the commutation is the overlap law's.
    """
    _current_ticks(plant, cpi, current_ref, k0, n, period_ns, rec, rec_offset, _work(), op, os)


@njit(cache=True, error_model="numpy", inline="always")
def _current_ticks(plant, cpi, current_ref, k0, n, period_ns, rec, rec_offset, work, op, os):
    y, p, env = plant.y, plant.p, plant.env
    gates, up, lo, ws, conn = work
    dt = period_ns / 1e9
    for j in range(n):
        k = k0 + j
        code = sensor_hall(y, p)
        u = current_pi_sample(cpi.state, cpi.p, code, y[Y_IA], y[Y_IB], y[Y_IC], current_ref)
        if op is None:   # (resolved at compile time: one specialisation each)
            decode_gates(code, u, gates)
        else:   # the measured currents are the plant's (no sensor fault on this path)
            overlap_gates(code, u, y[Y_IA], y[Y_IB], y[Y_IC], gates, op, os)
        if rec.record:
            m = rec_offset + j
            rec.hall[m] = code
            for i in range(N_PHASES):
                rec.currents[m, i] = y[Y_IA + i]
            rec.duty[m] = u
            for i in range(N_GATES):
                rec.gates[m, i] = gates[i]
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
    """The test of :func:`check_state`: finite state, currents and speeds in bounds."""
    for k in range(N_PHYSICAL):
        v = y[k]
        if not -math.inf < v < math.inf:
            return False
    for k in range(N_PHASES):
        if abs(y[Y_IA + k]) > max_current:
            return False
    return not (abs(y[Y_W]) * radius > max_speed or abs(y[Y_V]) > max_speed)


def check_state(y, radius, max_current, max_speed):
    """None if the physical state is sane, else a description of what diverged.

    ``y`` is the kernel state (phase currents [A] from ``Y_IA``, wheel speed
    [rad/s] at ``Y_W``, vehicle speed [m/s] at ``Y_V``); ``radius`` [m] turns the
    wheel speed into a circumferential speed. The decision is the compiled one the offline
    runner makes (:func:`state_in_bounds`); this adds the words.
    """
    if state_in_bounds(y, radius, max_current, max_speed):
        return None
    for k in range(N_PHYSICAL):
        v = y[k]
        if not -math.inf < v < math.inf:
            return f"non-finite state value y[{k}] = {v}"
    for k in range(N_PHASES):
        i = y[Y_IA + k]
        if abs(i) > max_current:
            return (f"phase current {'abc'[k]} = {i:.6g} A beyond divergence_current "
                    f"({max_current:g} A)")
    w = y[Y_W]
    if abs(w) * radius > max_speed:
        return (f"wheel speed {w:.6g} rad/s ({w * radius:.6g} m/s) beyond divergence_speed "
                f"({max_speed:g} m/s)")
    return f"vehicle speed {y[Y_V]:.6g} m/s beyond divergence_speed ({max_speed:g} m/s)"


@njit(cache=True, error_model="numpy")
def run_speed_ticks(plant, speed, traction, cpi, span, ratio, period_ns, srec, crec, bounds,
                    op=None, os=None):
    """Speed-loop ticks j0 .. j1 - 1 (``span`` = (j0, j1)) in one environment, ``ratio``
    current ticks of ``period_ns`` [ns] each: per speed tick the plant_state row
    ``srec.state[j]``, the speed loop (``speed.speed_pi_sample`` with ``speed``, a
    :class:`SpeedArrays`) on ``srec.speed_ref[j]`` [m/s] (current reference into
    ``srec.current_ref[j]``) and the current-loop ticks (``cpi``, ``crec`` as in
    :func:`run_current_ticks`). With ``traction.enabled`` the traction control
    (``traction.traction_sample``) limits the reference (into ``srec.traction_ref[j]``)
    before the current loop. With ``op`` and ``os`` (None: the six-step decoder) the
    commutation is ``commutation.overlap_gates``.

    :returns: -1, or the first speed tick after whose current ticks the state left its
        ``bounds`` (:func:`state_in_bounds`; the caller reports it).
    """
    y, aux = plant.y, plant.aux
    spi, tpi = speed.pi, traction.pi
    work = _work()
    j0, j1 = span
    for j in range(j0, j1):
        k0 = j * ratio
        speed_tick_values(y, plant.p, plant.env, aux, k0 * period_ns, plant.mark_t,
                          plant.mark_e)
        for i in range(aux.shape[0]):
            srec.state[j, i] = aux[i]
        if traction.enabled:   # the speed PI integrates what traction control passed
            i_ref = speed_pi_demand(spi.state, spi.p, speed.sp, speed.ss, srec.speed_ref[j],
                                    y[Y_W], y[Y_V])
            srec.current_ref[j] = i_ref
            i_ref = traction_sample(tpi.state, tpi.p, traction.tp, i_ref, y[Y_W], y[Y_V],
                                    aux[AUX_SLIP], aux[AUX_TIRE_FORCE], aux[AUX_FZ_FRONT])
            srec.traction_ref[j] = i_ref
            speed_pi_settle(spi.state, spi.p, speed.sp, speed.ss, i_ref)
        else:
            i_ref = speed_pi_sample(spi.state, spi.p, speed.sp, speed.ss, srec.speed_ref[j],
                                    y[Y_W], y[Y_V])
            srec.current_ref[j] = i_ref
        _current_ticks(plant, cpi, i_ref, k0, ratio, period_ns, crec,
                       k0 if crec.record else 0, work, op, os)
        if not state_in_bounds(y, bounds.radius, bounds.max_current, bounds.max_speed):
            return j
    return -1
