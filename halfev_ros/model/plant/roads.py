# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The tire models' ids and coefficient sets and the road presets: plain data (no numba).

:mod:`.tire` computes with them; the configuration checks road names against
:data:`ROADS` without loading compiled code.
"""

TIRE_PACEJKA89 = 0
TIRE_BCDE = 1
TIRE_MODELS = {"pacejka89": TIRE_PACEJKA89, "bcde": TIRE_BCDE}

# Pacejka '89 passenger tyre, dry road: b0..b8 (docs/model.md sec. 3, from the published '89 set).
PACEJKA89_DRY = (1.65, -21.3, 1144.0, 49.6, 226.0, 0.069, -0.006, 0.056, 0.486)

# Constant-coefficient road presets (B, C, D, E), the widely used set quoted in
# docs/model.md sec. 3.
BCDE_PRESETS = {
    "dry": (10.0, 1.9, 1.0, 0.97),
    "wet": (12.0, 2.3, 0.82, 1.0),
    "snow": (5.0, 2.0, 0.3, 1.0),
    "ice": (4.0, 2.0, 0.1, 1.0),
}

# Slots of the constant-coefficient vector; the '89 vector holds b0..b8 at indices 0..8.
BCDE_B, BCDE_C, BCDE_D, BCDE_E = range(4)
N_BCDE = 4
PACEJKA89_B1, PACEJKA89_B2 = 1, 2     # b1, b2: the peak force D = (b1*Fz + b2)*Fz

# No '89 sets are published for other surfaces: b1 and b2 (hence D, the peak
# force) are scaled by the peak-friction ratio of the BCDE presets to dry.
ROAD_PEAK_RATIO = {name: c[BCDE_D] / BCDE_PRESETS["dry"][BCDE_D]
                   for name, c in BCDE_PRESETS.items()}
ROADS = tuple(BCDE_PRESETS)

N_TIRE_COEFFS = 9
