# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Paper 2's BLDC drive on the test bench (config/bldc_drive_paper2.yaml, its Table 1).

Scenario config/scenarios/bldc_drive_paper2.yaml: speed step 0 -> 200 rad/s
with a 1 N m load, load step to 5 N m at 2 s; switching inverter at 10 kHz.
Expectations: the bench equation J dw/dt = Te - T_load - B w in steady state
(mean torque = load + B w) and the time scale of the paper's Fig. 6 (high
starting torque, constant torque after about 1.5 s).
"""

import numpy as np
import pytest

from halfev_ros.config.params import load_config
from halfev_ros.config.scenario import Scenario
from halfev_ros.sim.runner import run

KB_LINE = 0.5128      # V s/rad, paper 2 Table 1 (line-to-line, see the vehicle file)


@pytest.fixture(scope="module")
def config():
    return load_config("bldc_drive_paper2")


@pytest.fixture(scope="module")
def result(config):
    return run(config, Scenario.load("bldc_drive_paper2"), record_current=False)


def test_vehicle_file_holds_table_1(config):
    p = config["plant"]
    assert p["vehicle_layout"] == "motor_bench"
    assert ((p["dc_voltage"], p["inverter_mode"], p["pwm_frequency"])
            == (220.0, "switching", 10000.0))
    assert (p["phase_resistance"], p["phase_inductance"]) == (0.2, 8.5e-3)
    assert (p["wheel_inertia"], p["viscous_friction"]) == (0.089, 0.005)
    assert 2.0 * p["emf_constant"] == pytest.approx(KB_LINE)
    assert p["wheel_radius"] == 1.0      # speed references in m/s are rotor speeds in rad/s


def test_speed_settles_within_the_figure_time_scale(result):
    t = result.t
    w = result.column("wheel_speed")
    target = 200.0
    after = (t >= 1.5) & (t < 2.0)
    assert np.max(np.abs(w[after] - target)) < 0.005 * target
    assert np.max(w) < 1.01 * target                         # overshoot below 1 %
    # the load step is rejected within 0.5 s
    late = (t >= 2.5)
    assert np.max(np.abs(w[late] - target)) < 0.002 * target
    assert np.min(w[(t >= 2.0) & (t < 2.5)]) > 0.98 * target


def test_high_starting_torque_then_constant(result, config):
    t = result.t
    te = result.column("motor_torque")
    limit = config["speed_pi"]["current_limit"]
    start = t < 0.5
    # at the current limit the pair torque is Kb*I (two phases on their flat tops)
    assert np.mean(te[start]) == pytest.approx(KB_LINE * limit, rel=0.03)
    settled = (t >= 1.6) & (t < 2.0)
    assert np.mean(te[start]) > 5.0 * np.mean(te[settled])


@pytest.mark.parametrize("window, load", [((1.8, 2.0), 1.0), ((3.0, 4.0), 5.0)])
def test_steady_state_torque_is_load_plus_friction(result, config, window, load):
    """Mean torque = T_load + B*w within 0.5 % (the commutation ripple averages out
    over the window; the speed is constant within 0.1 % there)."""
    t = result.t
    m = (t >= window[0]) & (t < window[1])
    w = result.column("wheel_speed")[m]
    assert np.ptp(w) < 1e-3 * np.mean(w)
    expected = load + config["plant"]["viscous_friction"] * np.mean(w)
    assert np.mean(result.column("motor_torque")[m]) == pytest.approx(expected, rel=5e-3)


def test_line_back_emf_follows_kb(result):
    t = result.t
    m = t >= 3.0
    w = np.mean(result.column("wheel_speed")[m])
    # the line EMF ea - eb is trapezoidal with flat tops of +-Kb*w
    assert np.max(result.column("emf_ab")[m]) == pytest.approx(KB_LINE * w, rel=2e-3)
    assert np.min(result.column("emf_ab")[m]) == pytest.approx(-KB_LINE * w, rel=2e-3)
