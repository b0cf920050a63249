# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Hall sensors and the six-step (120-degree) commutation law.

Hall codes are packed as ``4*HA + 2*HB + HC``; sectors 1..6 read 100, 110, 010, 011,
001, 101, and 000 and 111 are invalid (all switches open). The command ``u`` in [-1, 1]
is complementary PWM on the two conducting legs (the pair sees ``u*Vdc``), NaN the
open bridge. :func:`decode_gates` is the six-step decoder, :func:`overlap_gates` the
overlapping commutation on the measured currents (``commutation.overlap``). The sector
table and the law: docs/model.md sec. 2 and 5, docs/modules.md, "commutation.py".
"""

import math

import numpy as np

from halfev_ros.model.jit import njit, njit_borrowing

N_LEGS = 3
LOWER = N_LEGS   # gates[k]: upper switch of leg k, gates[LOWER + k]: its lower switch
N_GATES = 2 * N_LEGS

SECTOR_CODES = np.array([0b100, 0b110, 0b010, 0b011, 0b001, 0b101], dtype=np.int64)

# code -> (high phase, low phase), -1 for the invalid codes 000 and 111.
HIGH_PHASE = np.full(8, -1, dtype=np.int64)
LOW_PHASE = np.full(8, -1, dtype=np.int64)
for _code, _high, _low in ((0b100, 0, 1), (0b110, 0, 2), (0b010, 1, 2),
                           (0b011, 1, 0), (0b001, 2, 0), (0b101, 2, 1)):
    HIGH_PHASE[_code] = _high
    LOW_PHASE[_code] = _low
del _code, _high, _low

# code -> the phase off in the sector and the sign of the flat top it held in the sector
# before (forward rotation: the outgoing phase, whose current decays through the diodes
# while its back-EMF is still on that flat top); 0 for the invalid codes.
FREE_PHASE = np.full(8, -1, dtype=np.int64)
FREE_SIGN = np.zeros(8)
for _code, _free, _sign in ((0b100, 2, 1.0), (0b110, 1, -1.0), (0b010, 0, 1.0),
                            (0b011, 2, -1.0), (0b001, 1, 1.0), (0b101, 0, -1.0)):
    FREE_PHASE[_code] = _free
    FREE_SIGN[_code] = _sign
del _code, _free, _sign


@njit(cache=True, error_model="numpy")
def hall_code(theta_e, hall_offset):
    """Hall code (0..7 packed HA HB HC) at electrical angle ``theta_e`` [rad].

    ``hall_offset`` [rad, electrical] shifts the sensors relative to the
    back-EMF; 0 places the sector edges at multiples of 60 degrees.
    """
    x = (theta_e + hall_offset) % (2.0 * math.pi)
    sector = int(x / (math.pi / 3.0))
    if sector > 5:  # x rounding up to exactly 2*pi
        sector = 5
    return SECTOR_CODES[sector]


@njit(cache=True, error_model="numpy")
def hall_bits(code, out):
    """Unpack a code into ``out[0:3]`` = HA, HB, HC."""
    out[0] = (code >> 2) & 1
    out[1] = (code >> 1) & 1
    out[2] = code & 1


@njit(cache=True, error_model="numpy")
def hall_from_bits(ha, hb, hc):
    """Pack HA, HB, HC (each 0 or 1) into a code."""
    return 4 * ha + 2 * hb + hc


@njit_borrowing(cache=True, error_model="numpy")
def decode_gates(code, u, gates):
    """Six switch duties ``gates`` = [S1, S2, S3, S1', S2', S3'] in [0, 1].

    Upper a b c then lower a b c. Invalid codes (000, 111) and ``u`` NaN (the
    open-bridge command, :data:`halfev_ros.contract.OPEN_BRIDGE`) give all switches
    off. ``u`` is clipped to [-1, 1].
    """
    for i in range(N_GATES):
        gates[i] = 0.0
    if code < 0 or code > 7 or u != u:
        return
    high = HIGH_PHASE[code]
    low = LOW_PHASE[code]
    if high < 0:
        return
    if u > 1.0:
        u = 1.0
    elif u < -1.0:
        u = -1.0
    gates[high] = 0.5 * (1.0 + u)
    gates[LOWER + high] = 0.5 * (1.0 - u)
    gates[low] = 0.5 * (1.0 - u)
    gates[LOWER + low] = 0.5 * (1.0 + u)


@njit(cache=True, error_model="numpy")
def _phase(index, ia, ib, ic):
    """The current of phase ``index`` (0 a, 1 b, 2 c) of ``ia, ib, ic`` [A]."""
    return ia if index == 0 else (ib if index == 1 else ic)


@njit(cache=True, error_model="numpy")
def pair_current(code, ia, ib, ic):
    """Pair current I = (i_high - i_low)/2 [A] for the sector of ``code``; 0 for invalid codes."""
    if code < 0 or code > 7:
        return 0.0
    high = HIGH_PHASE[code]
    if high < 0:
        return 0.0
    low = LOW_PHASE[code]
    i_high = _phase(high, ia, ib, ic)
    i_low = _phase(low, ia, ib, ic)
    return 0.5 * (i_high - i_low)


@njit(cache=True, error_model="numpy")
def _pair_with_outgoing(code, ia, ib, ic, weight):
    """``(i_high - i_low + weight*s*i_free)/2`` [A] for the sector of ``code`` (``s`` the sign
    of the flat top the phase that is off just left, ``weight`` +1 or -1); 0 for invalid
    codes. ``+ (-1*s)*i`` is exactly ``- s*i``, so both callers keep their rounding."""
    if code < 0 or code > 7:
        return 0.0
    high = HIGH_PHASE[code]
    if high < 0:
        return 0.0
    i_high = _phase(high, ia, ib, ic)
    i_low = _phase(LOW_PHASE[code], ia, ib, ic)
    i_free = _phase(FREE_PHASE[code], ia, ib, ic)
    return 0.5 * (i_high - i_low + weight * FREE_SIGN[code] * i_free)


@njit(cache=True, error_model="numpy")
def torque_current(code, ia, ib, ic):
    """Torque-equivalent current [A]: ``(i_high - i_low + s*i_free)/2`` for the sector of
    ``code``, with ``s`` the sign of the flat top the phase that is off just left; 0 for
    invalid codes.

    The torque is ``Kt*(Fa*ia + Fb*ib + Fc*ic)`` (docs/model.md sec. 1). Right after a
    commutation the incoming phase starts at 0 A while the outgoing one still carries the
    current on its flat top, so the pair current ``(i_high - i_low)/2`` reads about half
    of the torque's current; adding the outgoing phase with its flat-top sign gives
    ``Te/(2*Kt)`` as long as its back-EMF is still flat (its current has decayed long
    before its EMF ramp ends). Linear in the currents, so it keeps its sign through zero
    (unlike ``(|ia| + |ib| + |ic|)/2`` signed by the command). Forward rotation assumed.
    """
    return _pair_with_outgoing(code, ia, ib, ic, 1.0)


@njit(cache=True, error_model="numpy")
def incoming_current(code, ia, ib, ic):
    """Current of the phase that starts conducting in the sector of ``code`` [A], signed as
    the pair current: ``(i_high - i_low - s*i_free)/2`` (``s`` as in :func:`torque_current`);
    0 for invalid codes.

    With the phases' sum zero this is ``i_high`` where the high phase is the incoming one
    and ``-i_low`` where the low phase is. It equals the pair current once the outgoing
    phase has decayed, and reads 0 A at the first sample after a commutation, so a current
    PI on it raises the duty until the incoming phase carries the reference: the transfer
    between the phases, where the torque dips, is as short as the duty allows.
    """
    return _pair_with_outgoing(code, ia, ib, ic, -1.0)


# ---- overlapping commutation (outgoing-phase PWM), docs/model.md sec. 5 ----------------
# Parameter vector: per-phase Ke [V s/rad], Rs [ohm], Lc [H], pole pairs, the current-loop
# period dt [s] and the bus voltage Vdc [V] (the machine's constants, as a drive knows them).
OP_KE, OP_RS, OP_LC, OP_POLES, OP_DT, OP_VDC = range(6)
N_OVERLAP_PARAMS = 6
# State: the previous code, ticks since the last Hall edge, ticks so far, edges seen, the
# electrical speed estimate [rad/s], then the tick numbers of the last EDGE_HISTORY edges.
OS_CODE, OS_SINCE, OS_TICK, OS_EDGES, OS_SPEED = range(5)
EDGE_HISTORY = 7   # six sectors: one electrical period between the first and the last
N_OVERLAP_STATE = 5 + EDGE_HISTORY


def overlap_parameters(ke, rs, lc, pole_pairs, dt, vdc):
    """The ``OP_*`` vector of :func:`overlap_gates`: per-phase Ke [V s/rad], Rs [ohm],
    Lc = L - M [H], pole pairs, the current-loop period ``dt`` [s], the bus voltage [V]."""
    op = np.zeros(N_OVERLAP_PARAMS)
    op[OP_KE], op[OP_RS], op[OP_LC] = ke, rs, lc
    op[OP_POLES], op[OP_DT], op[OP_VDC] = pole_pairs, dt, vdc
    return op


@njit(cache=True, error_model="numpy")
def _hall_speed(code, os):
    """Ticks since the last Hall edge (1 in the tick that sees it); ``os[OS_SPEED]`` the
    electrical speed [rad per tick] over the last six sectors (one electrical period, so
    sensor spacing errors cancel), from the codes alone."""
    tick = os[OS_TICK]
    os[OS_TICK] = tick + 1.0
    if code != os[OS_CODE] and tick > 0.0:     # the first code is no edge
        n = int(os[OS_EDGES])
        if n < EDGE_HISTORY:
            os[5 + n] = tick
            os[OS_EDGES] = n + 1
        else:
            for i in range(EDGE_HISTORY - 1):
                os[5 + i] = os[6 + i]
            os[5 + EDGE_HISTORY - 1] = tick
        if os[OS_EDGES] == EDGE_HISTORY:
            span = os[5 + EDGE_HISTORY - 1] - os[5]
            if span > 0.0:
                os[OS_SPEED] = 2.0 * math.pi / span     # rad per tick
        os[OS_SINCE] = 0.0
    os[OS_CODE] = code
    os[OS_SINCE] += 1.0
    return os[OS_SINCE]


@njit(cache=True, error_model="numpy")
def overlap_gates(code, u, ia, ib, ic, gates, op, os):
    """:func:`decode_gates`, then while the outgoing phase still carries current, its leg
    PWM-ed so that the phase that stays on keeps its current (docs/model.md sec. 5).

    At a commutation the outgoing phase (off in the new sector, ``FREE_PHASE``) freewheels
    through a diode to a rail and decays at ``(Vdc + 2E)/(3Lc)`` while the incoming one
    rises at ``2(Vdc - E)/(3Lc)`` at full duty: below ``Vdc = 4E`` the decay is faster and
    the current of the phase that stays on, which carries the torque, dips (Carlson,
    Lajoie-Mazenc, Fagundes, IEEE Trans. Ind. Appl. 28(3), 1992). Holding the outgoing
    terminal at ``x = 2 v_s - v_i - 2 e_s + e_i + e_o - 3 Rs i_s`` (s: the phase that stays
    on, i: incoming, o: outgoing; v terminal voltages, e back-EMFs) makes ``di_s/dt = 0``:
    the outgoing decay slows to the incoming rise. The back-EMFs come from the electrical
    speed of the Hall edges (``_hall_speed``): flat tops for the phases that conduct, the
    outgoing one on its ramp from the time since the edge. The overlap acts only in a tick
    the natural decay would not finish (a short commutation does not dip), and never in
    the tick where the slowed decay ends (the leg would hold the current near zero).

    :param ia, ib, ic: measured phase currents [A]; :param op: ``OP_*`` parameters;
    :param os: ``OS_*`` state, zero at start (updated here, one call per current tick)
    """
    decode_gates(code, u, gates)
    since = _hall_speed(code, os)
    if code < 0 or code > 7 or HIGH_PHASE[code] < 0 or os[OS_SPEED] == 0.0 or u != u:
        return      # (u NaN: the bridge stays open)
    free = FREE_PHASE[code]
    s_out = FREE_SIGN[code]
    i_out = _phase(free, ia, ib, ic)
    if i_out * s_out <= 0.0:
        return      # the outgoing current has ended (or the code is a start-up one)
    stay = LOW_PHASE[code] if s_out > 0.0 else HIGH_PHASE[code]
    inc = HIGH_PHASE[code] if s_out > 0.0 else LOW_PHASE[code]
    vdc, lc, dt = op[OP_VDC], op[OP_LC], op[OP_DT]
    w_e = os[OS_SPEED] / dt        # [rad/s]: the estimate is in rad per tick
    emf = op[OP_KE] * w_e / op[OP_POLES]
    e_s, e_i = -s_out * emf, s_out * emf
    e_o = s_out * emf * (1.0 - 2.0 * w_e * (since - 0.5) * dt / (math.pi / 3.0))
    v_s, v_i = vdc * gates[stay], vdc * gates[inc]
    i_s = _phase(stay, ia, ib, ic)
    rail = 0.0 if s_out > 0.0 else vdc      # the freewheel diode's terminal
    x = 2.0 * v_s - v_i - 2.0 * e_s + e_i + e_o - 3.0 * op[OP_RS] * i_s
    x = min(max(x, 0.0), vdc)
    e_sum = e_s + e_i + e_o
    rate_x = (x - e_o - (v_s + v_i + x - e_sum) / 3.0 - op[OP_RS] * i_out) / lc
    rate_rail = (rail - e_o - (v_s + v_i + rail - e_sum) / 3.0 - op[OP_RS] * i_out) / lc
    if rate_x * s_out >= 0.0 or abs(i_out) < abs(rate_x) * dt or abs(i_out) < abs(rate_rail) * dt:
        return
    if s_out > 0.0:     # positive current: the upper switch against the lower diode
        gates[free] = x / vdc
        gates[LOWER + free] = 0.0
    else:               # negative current: the lower switch against the upper diode
        gates[free] = 0.0
        gates[LOWER + free] = 1.0 - x / vdc
