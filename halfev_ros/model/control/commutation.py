# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Hall sensors and the six-step (120-degree) commutation law.

Hall code ``HA HB HC`` through sectors 1..6 (theta_e in 0-60, ..., 300-360 deg)
is 100, 110, 010, 011, 001, 101; 000 and 111 are invalid. In each sector the
phase on its +1 flat top of ``F`` is driven high and the phase on its -1 flat
top low (docs/model.md sec. 2):

    sector  Hall  high  low
    1       100   A     B
    2       110   A     C
    3       010   B     C
    4       011   B     A
    5       001   C     A
    6       101   C     B

The command ``u`` in [-1, 1] is applied as complementary PWM on both
conducting legs: the high leg's upper switch at duty (1+u)/2, the low leg's at
(1-u)/2, so the pair sees ``u*Vdc`` on average. ``u < 0`` brakes and
regenerates. The third leg has both switches off.

Hall codes are packed as ``4*HA + 2*HB + HC``.
"""

import math

import numpy as np

from halfev_ros.model.jit import njit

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


@njit(cache=True, error_model="numpy")
def decode_gates(code, u, gates):
    """Six switch duties ``gates`` = [S1, S2, S3, S1', S2', S3'] in [0, 1].

    Upper a b c then lower a b c. Invalid codes (000, 111) give all switches
    off. ``u`` is clipped to [-1, 1].
    """
    for i in range(N_GATES):
        gates[i] = 0.0
    if code < 0 or code > 7:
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
    if code < 0 or code > 7:
        return 0.0
    high = HIGH_PHASE[code]
    if high < 0:
        return 0.0
    low = LOW_PHASE[code]
    free = FREE_PHASE[code]
    i_high = _phase(high, ia, ib, ic)
    i_low = _phase(low, ia, ib, ic)
    i_free = _phase(free, ia, ib, ic)
    return 0.5 * (i_high - i_low + FREE_SIGN[code] * i_free)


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
    if code < 0 or code > 7:
        return 0.0
    high = HIGH_PHASE[code]
    if high < 0:
        return 0.0
    low = LOW_PHASE[code]
    free = FREE_PHASE[code]
    i_high = _phase(high, ia, ib, ic)
    i_low = _phase(low, ia, ib, ic)
    i_free = _phase(free, ia, ib, ic)
    return 0.5 * (i_high - i_low - FREE_SIGN[code] * i_free)
