# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Speed loop: the speed PI with its feedback choice and the reference feedforward.

Per speed-loop sample of period ``dt`` [s] the error is taken on the wheel speed or the
vehicle speed (``feedback``), the ramp feedforward ``G_ff`` [A s^2/m] adds the pair
current of the reference's inertial torque (``G_ff = 0``: the plain PI), and behind a
downstream limiter (traction control) the sample splits into :func:`speed_pi_demand`
and :func:`speed_pi_settle` so the integrator does not wind up on current that never
reached the motor. The slope comes from successive references: deterministic, offline
and lockstep graph agree bit for bit. Equations: docs/model.md sec. 5 and
docs/modules.md, "speed.py".
"""

import numpy as np

from halfev_ros.model.control.pi import (
    MODE_CLAMPING,
    P_DT,
    P_KB,
    P_KI,
    P_KP,
    P_MAX,
    P_MIN,
    P_MODE,
    S_INTEGRAL,
    PIController,
    pi_step,
    pi_step_ff,
)
from halfev_ros.model.jit import njit_borrowing

FEEDBACK = {"wheel": 0, "vehicle": 1}
GOVERNOR_BAND = 0.1   # m/s: a cut holds the integrator until the speed is this close
FEEDBACK_VEHICLE = FEEDBACK["vehicle"]

# Layout of the speed-loop parameter vector: wheel radius r [m], FEEDBACK value,
# feedforward gain G_ff [A s^2/m] (0: none), sample period dt [s], the slope's lag
# factor dt/(tau + dt) (1: no lag).
SP_RADIUS, SP_FEEDBACK, SP_FF_GAIN, SP_DT, SP_FF_LAG = range(5)
N_SPEED_PARAMS = 5
# Layout of the speed-loop state: the previous reference [m/s], 1 once it holds one, the
# lagged slope [m/s^2]; 1 while a demand waits for its applied current, that sample's error
# e_k [rad/s], unlimited sum v_k [A], measured speed [m/s] and driver's reference [m/s]
# (speed_pi_demand / speed_pi_settle); 1 while a cut holds the integrator, and the
# direction of the approach (+1, -1).
(SS_PREV_REF, SS_PRIMED, SS_SLOPE, SS_PENDING, SS_ERROR, SS_SUM, SS_MEASURED, SS_TARGET,
 SS_GOVERNED, SS_GOV_SIGN) = range(10)
N_SPEED_STATE = 10


@njit_borrowing(cache=True, error_model="numpy")
def speed_pi_sample(pi_state, pi_p, sp, ss, v_ref, w, v):
    """One speed-loop sample: the pair-current reference [A] for the vehicle-speed reference
    ``v_ref`` [m/s] from the wheel speed ``w`` [rad/s] or the vehicle speed ``v`` [m/s]."""
    r = sp[SP_RADIUS]
    error = (v_ref - v) / r if sp[SP_FEEDBACK] == FEEDBACK_VEHICLE else v_ref / r - w
    gain = sp[SP_FF_GAIN]
    if gain == 0.0:
        return pi_step(pi_state, pi_p, error)
    slope = 0.0
    if ss[SS_PRIMED] != 0.0:
        slope = (v_ref - ss[SS_PREV_REF]) / sp[SP_DT]
    ss[SS_PREV_REF] = v_ref
    ss[SS_PRIMED] = 1.0
    ss[SS_SLOPE] += sp[SP_FF_LAG] * (slope - ss[SS_SLOPE])
    return pi_step_ff(pi_state, pi_p, error, gain * ss[SS_SLOPE])


@njit_borrowing(cache=True, error_model="numpy")
def speed_pi_demand(pi_state, pi_p, sp, ss, v_ref, w, v):
    """:func:`speed_pi_sample` without its integrator step: the pair-current reference [A];
    the step waits in ``ss`` for :func:`speed_pi_settle` with the current applied. After a
    cut the integrator holds until the speed is near ``v_ref`` (module docstring)."""
    r = sp[SP_RADIUS]
    measured = v if sp[SP_FEEDBACK] == FEEDBACK_VEHICLE else w * r
    error = (v_ref - v) / r if sp[SP_FEEDBACK] == FEEDBACK_VEHICLE else v_ref / r - w
    integrated = error
    if ss[SS_GOVERNED] != 0.0:
        if (v_ref - measured) * ss[SS_GOV_SIGN] > GOVERNOR_BAND:
            integrated = 0.0   # still on the way: the P part carries the approach
        else:
            ss[SS_GOVERNED] = 0.0
    ff = 0.0
    if sp[SP_FF_GAIN] != 0.0:
        slope = 0.0
        if ss[SS_PRIMED] != 0.0:
            slope = (v_ref - ss[SS_PREV_REF]) / sp[SP_DT]
        ss[SS_PREV_REF] = v_ref
        ss[SS_PRIMED] = 1.0
        ss[SS_SLOPE] += sp[SP_FF_LAG] * (slope - ss[SS_SLOPE])
        ff = sp[SP_FF_GAIN] * ss[SS_SLOPE]
    total = pi_p[P_KP] * error + pi_state[S_INTEGRAL] + ff
    ss[SS_PENDING] = 1.0
    ss[SS_ERROR] = integrated
    ss[SS_SUM] = total
    ss[SS_MEASURED] = measured
    ss[SS_TARGET] = v_ref
    return min(max(total, pi_p[P_MIN]), pi_p[P_MAX])


@njit_borrowing(cache=True, error_model="numpy")
def speed_pi_settle(pi_state, pi_p, sp, ss, applied):
    """The integrator step of the waiting :func:`speed_pi_demand` sample, with the current
    ``applied`` [A] that went on downstream (module docstring); nothing without one. A cut
    demand (``applied`` short of it) holds the integrator until the speed is near the
    reference."""
    if ss[SS_PENDING] == 0.0:
        return
    ss[SS_PENDING] = 0.0
    error = ss[SS_ERROR]
    total = ss[SS_SUM]
    if pi_p[P_MODE] == MODE_CLAMPING:
        if not ((total > applied and error > 0.0) or (total < applied and error < 0.0)):
            pi_state[S_INTEGRAL] += pi_p[P_KI] * pi_p[P_DT] * error
    else:
        pi_state[S_INTEGRAL] += pi_p[P_DT] * (pi_p[P_KI] * error + pi_p[P_KB] * (applied - total))
    if applied == min(max(total, pi_p[P_MIN]), pi_p[P_MAX]):
        return
    # cut: hold the integrator until the speed is within GOVERNOR_BAND of the reference
    sign = 1.0 if ss[SS_TARGET] > ss[SS_MEASURED] else -1.0
    if (ss[SS_TARGET] - ss[SS_MEASURED]) * sign > GOVERNOR_BAND:
        ss[SS_GOVERNED] = 1.0
        ss[SS_GOV_SIGN] = sign


def ramp_feedforward_gain(plant):
    """G_ff [A s^2/m] of the ``plant`` parameters: the pair current per m/s^2 of reference
    slope that accelerates the wheel and the vehicle (half_ev: ``(J/r + m*r)/(2*Kt)``,
    motor_bench: ``J/(r*2*Kt)``); 0 for the three-wheeler (no derived value: set
    ``speed_pi.feedforward_gain``)."""
    layout = plant["vehicle_layout"]
    r = plant["wheel_radius"]
    kt = plant["torque_constant"] or plant["emf_constant"]
    if layout == "half_ev":
        return (plant["wheel_inertia"] / r + plant["mass"] * r) / (2.0 * kt)
    if layout == "motor_bench":
        return plant["wheel_inertia"] / (r * 2.0 * kt)
    return 0.0


def feedforward_gain(speed_pi, plant):
    """The G_ff a run uses [A s^2/m]: 0 with ``feedforward: none``, else the set
    ``feedforward_gain`` or, when that is 0, the plant's :func:`ramp_feedforward_gain`."""
    if speed_pi["feedforward"] == "none":
        return 0.0
    return speed_pi["feedforward_gain"] or ramp_feedforward_gain(plant)


class SpeedLoop:
    """The speed PI (``pi``, a :class:`PIController`) with feedback and feedforward.

    :param params: speed_pi parameters (``feedforward_gain`` already resolved, see
        :func:`feedforward_gain`); :param dt: sample period [s]; :param radius: r [m]
    """

    def __init__(self, params, dt, radius):
        limit = params["current_limit"]
        self.pi = PIController(params["kp"], params["ki"], -limit, limit, dt,
                               params["anti_windup"], params["back_calculation_gain"])
        self.sp = np.zeros(N_SPEED_PARAMS)
        self.state = np.zeros(N_SPEED_STATE)
        self.sp[SP_RADIUS] = radius
        self.sp[SP_DT] = dt
        self.configure(params)

    def configure(self, params):
        """Feedback and feedforward from the parameters; take effect at the next sample."""
        self.sp[SP_FEEDBACK] = FEEDBACK[params["feedback"]]
        self.sp[SP_FF_GAIN] = (0.0 if params["feedforward"] == "none"
                               else params["feedforward_gain"])
        # the lag is the wheel's lead over the vehicle while the slip builds up: wheel feedback
        dt = self.sp[SP_DT]
        lag = params["feedforward_lag"] if params["feedback"] == "wheel" else 0.0
        self.sp[SP_FF_LAG] = dt / (lag + dt)

    def update(self, v_ref, w, v):
        """One sample: reference v_ref [m/s], wheel speed w [rad/s], vehicle speed v [m/s]."""
        return speed_pi_sample(self.pi.state, self.pi.p, self.sp, self.state, v_ref, w, v)

    def demand(self, v_ref, w, v):
        """:meth:`update` behind a limiter: the reference [A]; :meth:`settle` integrates."""
        return speed_pi_demand(self.pi.state, self.pi.p, self.sp, self.state, v_ref, w, v)

    def settle(self, applied):
        """The integrator step of the last :meth:`demand` with the ``applied`` current [A]."""
        speed_pi_settle(self.pi.state, self.pi.p, self.sp, self.state, applied)
