# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""One gates check: the plain-Python one (plant node, laws) decides as the compiled kernel's."""

import math

import numpy as np
import pytest

from halfev_ros.config.params import load_config
from halfev_ros.laws import OUTPUTS
from halfev_ros.model.plant import kernel as K
from halfev_ros.model.plant.inverter import SHOOT_THROUGH_MARGIN, gates_problem
from halfev_ros.model.plant.system import Plant

SAFE = [0.6, 0.0, 0.2, 0.4, 0.0, 0.8]   # legs a, c at upper + lower = 1, leg b open


def _cases():
    rng = np.random.default_rng(7)
    cases = [SAFE, [0.0] * 6, [1.0, 0.0, 0.0, 0.0, 1.0, 0.0],
             [0.6, 0.0, 0.0, 0.4 + 0.5 * SHOOT_THROUGH_MARGIN, 0.0, 0.0],   # rounding: safe
             [0.6, 0.0, 0.0, 0.4 + 4 * SHOOT_THROUGH_MARGIN, 0.0, 0.0],     # shoot-through
             [0.5, 0.5, 0.5, 0.5, 0.5, 0.6], [-0.1, 0, 0, 0, 0, 0], [1.1, 0, 0, 0, 0, 0],
             [math.nan, 0, 0, 0, 0, 0], [0, 0, math.inf, 0, 0, 0]]
    cases += [list(rng.uniform(-0.05, 0.8, 6)) for _ in range(200)]
    return cases


@pytest.fixture(scope="module")
def plant():
    return Plant(load_config("half_ev")["plant"])


def test_gates_problem_names_what_is_wrong():
    assert gates_problem(SAFE) is None
    assert gates_problem(SAFE[:5]) == "expected 6 duties, got 5"
    assert "finite and in [0, 1]" in gates_problem([math.nan] + SAFE[1:])
    assert "finite and in [0, 1]" in gates_problem([1.5] + SAFE[1:])
    assert "shoot-through" in gates_problem([0.7] + SAFE[1:])


@pytest.mark.parametrize("d", _cases())
def test_python_check_decides_as_the_compiled_plant(plant, d):
    # advance_checked (the compiled plant call) refuses unsafe duties with y unchanged
    y = plant.y.copy()
    code = K.advance_checked(y, plant.p, plant.env, np.zeros(6), 0.0, 1e-4, *d)
    assert (gates_problem(d) is None) == (code >= 0), (d, code)
    # a law's commutation answer is checked the same way
    check = OUTPUTS["commutation"][0]
    assert (check(d) is not None) == (gates_problem(d) is None)
