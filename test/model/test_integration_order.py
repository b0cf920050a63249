# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Convergence of the plant integration schemes against full RK4 at a small step.

Open loop, so that no controller enters the comparison: the half vehicle starts in steady
motion at 60 km/h on a dry road and the commutation decoder applies the steady duty + 0.1
for 0.3 s (3000 current-loop ticks; the pair current rises to about 80 A, the vehicle
accelerates). Each scheme runs at three steps (100, 50, 25 us) against full RK4 (``rk4``,
every stage evaluates every force) at 2.5 us. docs/configuration.md "Integration" quotes
these figures (docs/model.md sec. 8).

* Every step ends at the kinks of the trapezoidal back-EMF, so full RK4 keeps about its
  fourth order above the floor of the discrete events (about 4e-8 rad of rotor angle for
  every scheme below 50 us).
* ``rk4_midpoint_forces`` (default, at 50 us) is second order in the mechanical coupling;
  ``rk4_step_forces``, kept selectable, is first order.
"""

import math

import numpy as np
import pytest

from halfev_ros.config.params import load_config
from halfev_ros.model.control.commutation import decode_gates, pair_current
from halfev_ros.model.plant import kernel as K
from halfev_ros.model.plant import layout as L
from halfev_ros.model.plant.system import Plant, steady_state

STEPS = (100e-6, 50e-6, 25e-6)
DEFAULT_STEP = 50e-6
QUADRATURE_PER_STEP = 5   # torque samples per integration step of the mean-torque test
REFERENCE_STEP = 2.5e-6
N_TICKS = 3000
START_SPEED = 60.0 / 3.6    # m/s
DUTY_STEP = 0.1
KMH = 3.6


def open_loop(scheme, step):
    """(final state, pair current [A] after each tick) of the open-loop run."""
    vals = dict(load_config("half_ev")["plant"])
    vals["integration_scheme"] = scheme
    vals["integration_step"] = step
    y0, _, u0 = steady_state(vals, START_SPEED)
    plant = Plant(vals, y0)
    gates = np.zeros(6)
    pair = np.empty(N_TICKS)
    for k in range(N_TICKS):
        decode_gates(plant.hall_code(), u0 + DUTY_STEP, gates)
        plant.tick(gates)
        ia, ib, ic = plant.currents()
        pair[k] = pair_current(plant.hall_code(), ia, ib, ic)
    return plant.y.copy(), pair


@pytest.fixture(scope="module")
def runs():
    out = {("rk4", REFERENCE_STEP): open_loop("rk4", REFERENCE_STEP)}
    for scheme in ("rk4_midpoint_forces", "rk4_step_forces", "rk4"):
        for step in STEPS:
            out[scheme, step] = open_loop(scheme, step)
    return out


def errors(runs, scheme, step):
    """Errors against the reference at the end: rotor angle [rad], wheel speed [rad/s],
    vehicle speed [km/h], DC energy (relative); pair current [A], the median over the ticks
    (a Hall edge seen a tick earlier gives one large difference)."""
    yr, pr = runs["rk4", REFERENCE_STEP]
    y, pair = runs[scheme, step]
    return {"theta": abs(y[L.Y_THETA] - yr[L.Y_THETA]),
            "w": abs(y[L.Y_W] - yr[L.Y_W]),
            "v": abs(y[L.Y_V] - yr[L.Y_V]) * KMH,
            "pair": float(np.median(np.abs(pair - pr))),
            "e_dc": abs(y[L.E_DC] - yr[L.E_DC]) / abs(yr[L.E_DC])}


def order(e_coarse, e_fine, ratio):
    """Observed order of convergence between two steps ``ratio`` apart."""
    return math.log(e_coarse / e_fine) / math.log(ratio)


def test_default_scheme_is_midpoint_forces():
    assert load_config("half_ev")["plant"]["integration_scheme"] == "rk4_midpoint_forces"


def test_midpoint_forces_converge_at_second_order(runs):
    e = [errors(runs, "rk4_midpoint_forces", h) for h in STEPS]
    for key in ("theta", "w", "v", "e_dc"):
        assert order(e[0][key], e[1][key], 2.0) > 1.8, key
    # below 50 us the rotor angle reaches the floor every scheme shares: the held midpoint
    # forces add nothing visible there
    full = errors(runs, "rk4", STEPS[2])
    assert e[2]["theta"] < 1.2 * full["theta"]


def test_full_rk4_keeps_its_order_with_the_steps_ended_at_the_emf_kinks(runs):
    """Without the splits at the kinks RK4 itself was near second order (wheel speed 1.6,
    vehicle speed 1.4 from 100 to 50 us)."""
    e = [errors(runs, "rk4", h) for h in STEPS]
    assert order(e[0]["w"], e[1]["w"], 2.0) > 2.8
    assert order(e[0]["v"], e[1]["v"], 2.0) > 2.8
    assert order(e[0]["e_dc"], e[1]["e_dc"], 2.0) > 2.5


def test_step_forces_stay_first_order(runs):
    """The held first-stage forces: the rotor angle error only about halves per halving."""
    e = [errors(runs, "rk4_step_forces", h) for h in STEPS]
    assert order(e[0]["theta"], e[2]["theta"], 4.0) < 1.4


# What the default had (rk4_midpoint_forces at 25 us, before the steps ended at the EMF
# kinks): its figures in docs/configuration.md, which the 50 us default must not exceed.
FORMER_DEFAULT_BOUNDS = {"theta": 3e-7, "w": 3e-6, "v": 1e-6, "pair": 5.1e-4, "e_dc": 1.1e-6}


def test_default_step_accuracy_bounds(runs):
    """The bounds docs/configuration.md "Integration" states for the default 50 us (the
    measured figures with margin), each below the former 25 us default's."""
    assert load_config("half_ev")["plant"]["integration_step"] == DEFAULT_STEP
    e = errors(runs, "rk4_midpoint_forces", DEFAULT_STEP)
    old = errors(runs, "rk4_step_forces", DEFAULT_STEP)
    assert e["theta"] < 1e-7
    assert e["w"] < 3e-6
    assert e["v"] < 2e-7
    assert e["pair"] < 2e-5
    assert e["e_dc"] < 5e-7
    for key, bound in FORMER_DEFAULT_BOUNDS.items():
        assert e[key] < bound, key
    # the rotor angle, the one the Hall edges hang on, ten times closer than the held scheme
    assert e["theta"] < 0.1 * old["theta"]


def test_plant_state_mean_torque_is_the_period_mean():
    """plant_state motor_torque_mean against an independent quadrature: the same open-loop
    drive at 80 km/h advanced 10 us per call (a fifth of the integration step, so that the
    trapezoid rule follows the commutation ripple), the instantaneous torque sampled at
    every call and averaged by the trapezoid rule over each speed-loop period."""
    vals = dict(load_config("half_ev")["plant"])
    y0, _, u0 = steady_state(vals, 80.0 / 3.6)
    plant = Plant(vals, y0)
    gates = np.zeros(6)
    aux = np.zeros(L.NAUX)
    step = vals["integration_step"] / QUADRATURE_PER_STEP
    n_sub = int(round(plant.dt / step))
    ratio = int(round(vals["current_loop_rate"] / vals["speed_loop_rate"]))
    plant.state_values()
    means, quadrature = [], []
    for _ in range(100):
        torque = []
        for _ in range(ratio):
            decode_gates(plant.hall_code(), u0, gates)
            for _ in range(n_sub):
                K.evaluate(plant.y, plant.p, plant.env, aux)
                torque.append(aux[L.AUX_MOTOR_TORQUE])
                K.advance(plant.y, plant.p, plant.env, gates, 0.0, step)
            plant.tick_index += 1
        K.evaluate(plant.y, plant.p, plant.env, aux)
        torque.append(aux[L.AUX_MOTOR_TORQUE])
        means.append(plant.state_values()[L.AUX_MOTOR_TORQUE_MEAN])
        quadrature.append(np.trapezoid(torque, dx=step) / (ratio * plant.dt))
    means = np.array(means)
    # the commutation ripple is large (std of the per-period means alone over 1 N m) ...
    assert np.std(means) > 1.0
    # ... and the mean follows the quadrature within its error at the commutation kinks
    assert np.abs(means - np.array(quadrature)).max() < 0.1
