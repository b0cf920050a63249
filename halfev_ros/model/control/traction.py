# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Traction control: a slip PI that limits the pair-current reference (docs/model.md sec. 5).

Between the speed PI and the current PI, per speed-loop sample of period ``dt`` [s]:

    slip      lambda = (w*r - V) / max(|w*r|, |V|, v_min)    (the tire's slip ratio, sec. 3)
    s         = lambda while the demand i_d >= 0 (traction), -lambda while it brakes
    limit     i_lim = clip(Kp*(s* - s) + I, 0, i_max)        (PI with clamping, ``pi_step``)
    output    i = sign(i_d) * min(|i_d|, i_lim)

``s*`` is the target slip (below the tire's peak, where the force still grows with slip).
Away from the limit ``s < s*``, the integrator stays at ``i_max`` and the demand passes
unchanged; when the wheel spins up (or locks under regenerative braking) the limit falls
until the slip sits at the target. The wheel speed ``w`` [rad/s] and the vehicle speed
``V`` [m/s] (the free rear wheel's) are the speed loop's own measurements.
"""

import numpy as np

from halfev_ros.model.control.pi import PIController, pi_step
from halfev_ros.model.jit import njit

# Layout of the traction parameter vector: wheel radius r [m], target slip s* [1], the
# slip's speed floor v_min [m/s].
TP_RADIUS, TP_TARGET, TP_SPEED_MIN = range(3)
N_TRACTION_PARAMS = 3


@njit(cache=True, error_model="numpy")
def traction_sample(pi_state, pi_p, tp, demand, w, v):
    """One sample: the limited pair-current reference [A] for the speed PI's ``demand`` [A]
    from the wheel speed ``w`` [rad/s] and the vehicle speed ``v`` [m/s]."""
    wr = w * tp[TP_RADIUS]
    den = max(abs(wr), abs(v), tp[TP_SPEED_MIN])
    slip = (wr - v) / den
    if demand < 0.0:
        slip = -slip
    limit = pi_step(pi_state, pi_p, tp[TP_TARGET] - slip)
    if demand >= 0.0:
        return min(demand, limit)
    return max(demand, -limit)


class TractionControl:
    """The slip PI (``pi``) and its parameter vector ``tp``, from the traction parameters.

    :param params: traction parameters; :param dt: speed-loop period [s]; :param radius: r [m]
    """

    def __init__(self, params, dt, radius):
        limit = params["current_limit"]
        self.pi = PIController(params["kp"], params["ki"], 0.0, limit, dt, "clamping")
        self.pi.reset(limit)   # no restriction until the slip reaches the target
        self.tp = np.zeros(N_TRACTION_PARAMS)
        self.tp[TP_RADIUS] = radius
        self.configure(params)

    def configure(self, params):
        """Target slip, gains and speed floor; take effect at the next sample."""
        self.tp[TP_TARGET] = params["target_slip"]
        self.tp[TP_SPEED_MIN] = params["slip_speed_min"]
        self.pi.set_gains(params["kp"], params["ki"])

    def update(self, demand, w, v):
        """One sample: demand [A], wheel speed w [rad/s], vehicle speed v [m/s]."""
        return traction_sample(self.pi.state, self.pi.p, self.tp, demand, w, v)
