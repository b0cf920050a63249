# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Discrete-time cascade controllers: speed PI -> current reference, current PI -> u.

The cascade of docs/model.md sec. 5. PI law at sample k with period ``dt`` [s]
(forward-Euler integrator, the output uses the integral of the previous samples)::

    v_k = Kp*e_k + I_k ;  u_k = clip(v_k, u_min, u_max)
    clamping:          I_{k+1} = I_k + Ki*dt*e_k, skipped while v_k is beyond a
                       limit and e_k drives it further out (conditional integration)
    back-calculation:  I_{k+1} = I_k + dt*(Ki*e_k + Kb*(u_k - v_k))

The update functions are compiled so the offline runner and the ROS nodes
execute the same machine code and agree bit for bit.
"""

import numpy as np

from halfev_ros.model.control.commutation import incoming_current, pair_current, torque_current
from halfev_ros.model.jit import njit_borrowing

ANTI_WINDUP = {"clamping": 0, "back_calculation": 1}

# Measured current of the current loop (docs/model.md sec. 5): "incoming" the phase that
# starts conducting (commutation.incoming_current), "pair" I = (i_high - i_low)/2, "torque"
# Te/(2*Kt) through commutation (commutation.torque_current).
MEASUREMENT = {"incoming": 0, "pair": 1, "torque": 2}
MEASURE_PAIR = MEASUREMENT["pair"]
MEASURE_TORQUE = MEASUREMENT["torque"]

# Layout of the PI parameter vector: gains Kp, Ki, output limits, anti-windup mode
# (ANTI_WINDUP value), back-calculation gain Kb [1/s], sample period dt [s], and the
# current loop's MEASUREMENT value (unused by the speed PI).
P_KP, P_KI, P_MIN, P_MAX, P_MODE, P_KB, P_DT, P_MEASUREMENT = range(8)
N_PI_PARAMS = 8
MODE_CLAMPING = ANTI_WINDUP["clamping"]
# Layout of the PI state vector: the integral I_k [output unit].
S_INTEGRAL = 0
N_PI_STATE = 1


@njit_borrowing(cache=True, error_model="numpy")
def pi_step(state, p, error):
    """One PI sample: returns the limited output and advances ``state[S_INTEGRAL]``."""
    return pi_step_ff(state, p, error, 0.0)


@njit_borrowing(cache=True, error_model="numpy")
def pi_step_ff(state, p, error, feedforward):
    """:func:`pi_step` with ``feedforward`` [output unit] added before the limit; the
    anti-windup acts on the sum."""
    v = p[P_KP] * error + state[S_INTEGRAL] + feedforward
    u = v
    if u > p[P_MAX]:
        u = p[P_MAX]
    elif u < p[P_MIN]:
        u = p[P_MIN]
    if p[P_MODE] == MODE_CLAMPING:
        if not ((v > p[P_MAX] and error > 0.0) or (v < p[P_MIN] and error < 0.0)):
            state[S_INTEGRAL] += p[P_KI] * p[P_DT] * error
    else:
        state[S_INTEGRAL] += p[P_DT] * (p[P_KI] * error + p[P_KB] * (u - v))
    return u


@njit_borrowing(cache=True, error_model="numpy")
def current_pi_sample(state, p, code, ia, ib, ic, i_ref):
    """One current-loop sample: the command u for the reference ``i_ref`` [A] and the current
    measured (``p[P_MEASUREMENT]``) in the sector of Hall ``code`` from the phase currents
    ``ia, ib, ic`` [A]."""
    mode = p[P_MEASUREMENT]
    if mode == MEASURE_PAIR:
        return pi_step(state, p, i_ref - pair_current(code, ia, ib, ic))
    if mode == MEASURE_TORQUE:
        return pi_step(state, p, i_ref - torque_current(code, ia, ib, ic))
    return pi_step(state, p, i_ref - incoming_current(code, ia, ib, ic))


class PIController:
    """PI controller with output limits and anti-windup.

    :param kp: proportional gain [output unit / error unit]
    :param ki: integral gain [output unit / (error unit * s)]
    :param out_min, out_max: output limits
    :param dt: sample period [s]
    :param anti_windup: 'clamping' or 'back_calculation'
    :param kb: back-calculation gain [1/s]; default Ki/Kp
    """

    def __init__(self, kp, ki, out_min, out_max, dt, anti_windup="clamping", kb=None):
        if anti_windup not in ANTI_WINDUP:
            raise ValueError(f"anti_windup: expected one of {sorted(ANTI_WINDUP)}, "
                             f"got {anti_windup!r}")
        if not out_min < out_max:
            raise ValueError(f"output limits: expected out_min < out_max, "
                             f"got {out_min}, {out_max}")
        self.p = np.zeros(N_PI_PARAMS)
        self.state = np.zeros(N_PI_STATE)
        self.p[P_MIN] = out_min
        self.p[P_MAX] = out_max
        self.p[P_DT] = dt
        self.p[P_MODE] = ANTI_WINDUP[anti_windup]
        self.set_gains(kp, ki, kb)

    def set_gains(self, kp, ki, kb=None):
        """Change the gains; takes effect at the next sample."""
        self.p[P_KP] = kp
        self.p[P_KI] = ki
        self.p[P_KB] = (ki / kp if kp > 0 else 0.0) if kb is None or kb <= 0 else kb

    def reset(self, integral=0.0):
        self.state[S_INTEGRAL] = integral

    @property
    def integral(self):
        return float(self.state[S_INTEGRAL])

    def update(self, error):
        """One sample with ``error`` = reference - measurement; returns the output."""
        return pi_step(self.state, self.p, error)


def speed_controller(params, dt):
    """Speed PI on the wheel speed [rad/s] -> pair-current reference [A], from the speed_pi
    parameters (the plain PI; ``speed.SpeedLoop`` adds feedback choice and feedforward)."""
    limit = params["current_limit"]
    return PIController(params["kp"], params["ki"], -limit, limit, dt,
                        params["anti_windup"], params["back_calculation_gain"])


def current_controller(params, dt):
    """Current PI on the measured current [A] (``measurement``) -> command u in
    [-duty_limit, duty_limit]."""
    limit = params["duty_limit"]
    pi = PIController(params["kp"], params["ki"], -limit, limit, dt,
                      params["anti_windup"], params["back_calculation_gain"])
    pi.p[P_MEASUREMENT] = MEASUREMENT[params["measurement"]]
    return pi
