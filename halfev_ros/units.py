# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Unit conversion factors shared by the package (SI inside, km/h and rpm for people).

Multiply a value in the unit on the right of ``_PER_`` to get the unit on the
left: ``v_kmh = v_mps * KMH_PER_MPS``, ``v_mps = v_kmh * MPS_PER_KMH``.
"""

import math

KMH_PER_MPS = 3.6                   # km/h per m/s
MPS_PER_KMH = 1.0 / 3.6             # m/s per km/h
RPM_PER_RAD_S = 30.0 / math.pi      # rpm per rad/s
