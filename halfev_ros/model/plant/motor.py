# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""BLDC motor with trapezoidal back-EMF (star connection, no saturation).

Phase equations (docs/model.md sec. 1; paper 1 eq. 1-3, 10), k = a, b, c::

    v_k = Rs*i_k + Lc*di_k/dt + e_k + v_n
    e_k = Ke * w_m * F(theta_e - k*2*pi/3)
    Te  = Kt * sum_k F(theta_e - k*2*pi/3) * i_k
    i_a + i_b + i_c = 0

``Lc = L - M`` [H], ``theta_e = p*theta_m`` [rad], ``w_m`` rotor speed [rad/s].
The torque is formed from ``F`` and the currents, never as ``e*i/w``, so it is
defined at standstill.
"""

import math

import numpy as np

from halfev_ros.model.jit import njit

TWO_PI = 2.0 * math.pi
PHASE_SHIFT = TWO_PI / 3.0
INV_TWO_PI = 1.0 / TWO_PI


@njit(cache=True, error_model="numpy")
def trapezoid(theta_e):
    """Unit trapezoid F(theta_e) over one electrical period (paper 1, eq. 2).

    +1 on [0, 2pi/3), linear fall to -1 on [2pi/3, pi), -1 on [pi, 5pi/3),
    linear rise to +1 on [5pi/3, 2pi). Dimensionless.
    """
    return _trapezoid_wrapped(theta_e % TWO_PI)


@njit(cache=True, error_model="numpy")
def _trapezoid_wrapped(x):
    """F at an angle already wrapped into [0, 2pi)."""
    if x < 2.0 * math.pi / 3.0:
        return 1.0
    if x < math.pi:
        return 1.0 - 6.0 * (x - 2.0 * math.pi / 3.0) / math.pi
    if x < 5.0 * math.pi / 3.0:
        return -1.0
    return -1.0 + 6.0 * (x - 5.0 * math.pi / 3.0) / math.pi


@njit(cache=True, error_model="numpy")
def phase_shapes(theta_e):
    """(F_a, F_b, F_c) at electrical angle ``theta_e`` with one angle wrap for all three (by
    floor, cheaper than a float modulo on the plant's hot path)."""
    x = theta_e - TWO_PI * math.floor(theta_e * INV_TWO_PI)
    if x >= TWO_PI:   # rounding at the ends of the period
        x -= TWO_PI
    elif x < 0.0:
        x += TWO_PI
    xb = x - PHASE_SHIFT
    if xb < 0.0:
        xb += TWO_PI
    xc = x - 2.0 * PHASE_SHIFT
    if xc < 0.0:
        xc += TWO_PI
    return _trapezoid_wrapped(x), _trapezoid_wrapped(xb), _trapezoid_wrapped(xc)


@njit(cache=True, error_model="numpy")
def shape_functions(theta_e, out):
    """Write F_a, F_b, F_c at electrical angle ``theta_e`` into ``out[0:3]``."""
    out[0], out[1], out[2] = phase_shapes(theta_e)


@njit(cache=True, error_model="numpy")
def electromagnetic_torque(kt, fa, fb, fc, ia, ib, ic):
    """Te = Kt * (Fa*ia + Fb*ib + Fc*ic) [N m]; kt per phase [N m/A]."""
    return kt * (fa * ia + fb * ib + fc * ic)


class BLDCMotor:
    """Parameter holder and reference (slow, readable) equations of the motor.

    The compiled plant kernel uses the same ``trapezoid`` and
    ``electromagnetic_torque`` functions; this class serves users and tests.

    :param phase_resistance: Rs [ohm]
    :param phase_inductance: Lc = L - M [H]
    :param emf_constant: Ke per phase [V s/rad] (= Kt [N m/A])
    :param pole_pairs: p
    """

    def __init__(self, phase_resistance, phase_inductance, emf_constant, pole_pairs):
        self.rs = float(phase_resistance)
        self.lc = float(phase_inductance)
        self.ke = float(emf_constant)
        self.p = int(pole_pairs)

    def back_emf(self, theta_m, w_m):
        """Phase back-EMFs [ea, eb, ec] in V at rotor angle theta_m [rad], speed w_m [rad/s]."""
        f = np.empty(3)
        shape_functions(self.p * theta_m, f)
        return self.ke * w_m * f

    def torque(self, theta_m, currents):
        """Electromagnetic torque [N m] for phase currents [ia, ib, ic] in A."""
        f = np.empty(3)
        shape_functions(self.p * theta_m, f)
        return electromagnetic_torque(self.ke, f[0], f[1], f[2], *currents[:3])

    def rhs(self, currents, terminal_voltages, theta_m, w_m):
        """di/dt [A/s] with all three phases connected to the given terminal voltages [V].

        The star-point voltage follows from the current constraint:
        ``v_n = (sum(v_k) - sum(e_k)) / 3`` (the resistive terms cancel as sum(i) = 0).
        """
        e = self.back_emf(theta_m, w_m)
        v = np.asarray(terminal_voltages, dtype=float)
        vn = (v.sum() - e.sum()) / 3.0
        return (v - self.rs * np.asarray(currents, dtype=float) - e - vn) / self.lc
