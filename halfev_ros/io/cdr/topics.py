# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The hot topics of the contract, one serialized message at a time, in the contract's words.

The graph's own publishers send ``hall``, ``phase_currents``, ``duty``, ``gates`` and the
Float64 topics as raw CDR with an empty ``MultiArrayLayout``, so the per-tick path builds
no message objects: ``<topic>_bytes(...)`` encodes (one bound ``struct`` packer),
``<topic>_from_bytes(data)`` decodes, None when the bytes are not the fast form (the
caller's checked path takes those). The values are the exact doubles: lockstep results
are unchanged bit for bit. The table and the Hall lookup: docs/topics.md, "Raw CDR on the
hot path".
"""

import functools

from halfev_ros.io.cdr.layout import ENCAPSULATION
from halfev_ros.io.cdr.message import (
    FLOAT64,
    FLOAT64_ARRAY,
    float64_from_bytes,
    float64_six_from_bytes,
    float64_triple_from_bytes,
    uint8_multiarray_bytes,
)


def hall_bits(code: int) -> list[int]:
    """[HA, HB, HC] of the packed Hall code ``4*HA + 2*HB + HC`` (0..7)."""
    return [(code >> 2) & 1, (code >> 1) & 1, code & 1]


# the eight possible hall messages, indexed by the packed code
HALL_BYTES = tuple(uint8_multiarray_bytes(hall_bits(code)) for code in range(8))
# the six valid hall messages, unpadded and padded to 20 bytes -> packed code
HALL_CODE = {data: code for code in range(1, 7)
             for data in (HALL_BYTES[code], HALL_BYTES[code] + b"\x00")}

hall_bytes = HALL_BYTES.__getitem__          # hall_bytes(code) for a code 0..7
hall_code_from_bytes = HALL_CODE.get         # the code 1..6 of a hall message, else None

# phase_currents_bytes(ia, ib, ic) [A]
phase_currents_bytes = functools.partial(FLOAT64_ARRAY[3].pack, ENCAPSULATION, 0, 0, 3, 0)
phase_currents_from_bytes = float64_triple_from_bytes   # (ia, ib, ic) [A]

# gates_bytes(s1, s2, s3, s1_, s2_, s3_): switch duties in [0, 1], upper a b c then lower a b c
gates_bytes = functools.partial(FLOAT64_ARRAY[6].pack, ENCAPSULATION, 0, 0, 6, 0)
gates_from_bytes = float64_six_from_bytes

duty_bytes = functools.partial(FLOAT64.pack, ENCAPSULATION)   # duty_bytes(u), u in [-1, 1]
duty_from_bytes = float64_from_bytes
