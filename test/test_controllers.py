"""Discrete PI controllers: limits, clamping and back-calculation anti-windup.

Every expected sequence is stepped by hand from the law in
:mod:`halfev_ros.model.control.pi`'s docstring (forward-Euler integrator, output
uses the integral of the previous samples). Values are exact binary-friendly
numbers where possible, so the tolerance only covers float rounding.
"""

import numpy as np
import pytest

from halfev_ros.model.control.pi import PIController, current_controller, speed_controller
from halfev_ros.config.params import load_config

ROUND = 1e-12  # a handful of float additions of O(1) numbers


def run(pi, errors):
    outs, integrals = [], []
    for e in errors:
        outs.append(pi.update(e))
        integrals.append(pi.integral)
    return outs, integrals


def test_unsaturated_pi_is_kp_e_plus_sum_ki_dt_e():
    pi = PIController(kp=2.0, ki=10.0, out_min=-100.0, out_max=100.0, dt=0.1)
    errors = [0.3, -0.2, 0.5, 0.0, 1.0]
    outs, _ = run(pi, errors)
    integral = 0.0
    for e, u in zip(errors, outs):
        # the output at sample k uses the integral of samples 0..k-1
        assert u == pytest.approx(2.0 * e + integral, abs=ROUND)
        integral += 10.0 * 0.1 * e


def test_clamping_hand_sequence():
    # kp 2, ki 10, dt 0.1 -> ki*dt = 1; limits [-1, 1]
    pi = PIController(2.0, 10.0, -1.0, 1.0, 0.1, anti_windup="clamping")
    errors = [0.3, 0.3, 0.3, 0.3, -0.1, -0.1]
    # k  v = 2e + I     u      integrate?                        I after
    # 0  0.6            0.6    yes                               0.3
    # 1  0.6+0.3=0.9    0.9    yes                               0.6
    # 2  0.6+0.6=1.2    1.0    no (v > max, e > 0)               0.6
    # 3  1.2            1.0    no                                0.6
    # 4  -0.2+0.6=0.4   0.4    yes                               0.5
    # 5  -0.2+0.5=0.3   0.3    yes                               0.4
    outs, integrals = run(pi, errors)
    np.testing.assert_allclose(outs, [0.6, 0.9, 1.0, 1.0, 0.4, 0.3], atol=ROUND)
    np.testing.assert_allclose(integrals, [0.3, 0.6, 0.6, 0.6, 0.5, 0.4], atol=ROUND)


def test_clamping_integrates_when_the_error_pulls_back_from_the_limit():
    pi = PIController(2.0, 10.0, -1.0, 1.0, 0.1, anti_windup="clamping")
    pi.reset(2.0)
    # v = 2*(-0.1) + 2.0 = 1.8 > max, but e < 0 drives it inwards: integrate, I = 2.0 - 0.1
    assert pi.update(-0.1) == 1.0
    assert pi.integral == pytest.approx(1.9, abs=ROUND)
    # negative side, mirrored: v = 2*(-0.3) - 0.6 = -1.2 < min and e < 0: hold
    pi.reset(-0.6)
    assert pi.update(-0.3) == -1.0
    assert pi.integral == pytest.approx(-0.6, abs=ROUND)


def test_clamping_recovers_without_windup():
    # A long saturation must not delay the recovery: with clamping the integral stays at the
    # value it had when the output hit the limit, so one sample with a negative error already
    # brings the output below the limit. A plain PI would have integrated 100 more samples.
    pi = PIController(2.0, 10.0, -1.0, 1.0, 0.1, anti_windup="clamping")
    run(pi, [0.3] * 100)
    assert pi.integral == pytest.approx(0.6, abs=ROUND)
    assert pi.update(-0.1) == pytest.approx(0.4, abs=ROUND)


def test_back_calculation_hand_sequence():
    # kp 2, ki 10, kb 5, dt 0.1; I += dt*(ki*e + kb*(u - v))
    pi = PIController(2.0, 10.0, -1.0, 1.0, 0.1, anti_windup="back_calculation", kb=5.0)
    errors = [0.3] * 5
    # k  v              u     I after
    # 0  0.6            0.6   0 + 0.1*(3 + 0)            = 0.3
    # 1  0.9            0.9   0.3 + 0.3                  = 0.6
    # 2  1.2            1.0   0.6 + 0.1*(3 + 5*(-0.2))   = 0.8
    # 3  0.6+0.8=1.4    1.0   0.8 + 0.1*(3 + 5*(-0.4))   = 0.9
    # 4  1.5            1.0   0.9 + 0.1*(3 + 5*(-0.5))   = 0.95
    outs, integrals = run(pi, errors)
    np.testing.assert_allclose(outs, [0.6, 0.9, 1.0, 1.0, 1.0], atol=ROUND)
    np.testing.assert_allclose(integrals, [0.3, 0.6, 0.8, 0.9, 0.95], atol=ROUND)


def test_back_calculation_settles_where_ki_e_balances_kb_excess():
    # Fixed point of the integral under saturation: ki*e = kb*(v - u) -> v = 1 + 3/5 = 1.6,
    # I = v - kp*e = 1.0. The gap to it halves every sample (factor 1 - dt*kb = 0.5).
    pi = PIController(2.0, 10.0, -1.0, 1.0, 0.1, anti_windup="back_calculation", kb=5.0)
    run(pi, [0.3] * 60)
    assert pi.integral == pytest.approx(1.0, abs=1e-12)


def test_back_calculation_default_gain_is_ki_over_kp():
    a = PIController(2.0, 10.0, -1.0, 1.0, 0.1, anti_windup="back_calculation")
    b = PIController(2.0, 10.0, -1.0, 1.0, 0.1, anti_windup="back_calculation", kb=5.0)
    errors = [0.3, 0.5, 0.5, -0.4, 0.2, 0.9, -1.0]
    assert run(a, errors) == run(b, errors)


@pytest.mark.parametrize("mode", ["clamping", "back_calculation"])
def test_output_limits_are_respected(mode):
    pi = PIController(3.0, 50.0, -0.5, 2.0, 1e-3, anti_windup=mode)
    rng = np.random.default_rng(1)
    outs, _ = run(pi, rng.normal(0.0, 2.0, 5000))
    assert min(outs) >= -0.5 and max(outs) <= 2.0
    assert min(outs) == -0.5 and max(outs) == 2.0  # the limits are reached


def test_gain_change_takes_effect_at_the_next_sample():
    pi = PIController(2.0, 10.0, -10.0, 10.0, 0.1)
    pi.update(1.0)                      # I = 1
    pi.set_gains(4.0, 20.0)
    assert pi.update(1.0) == pytest.approx(4.0 + 1.0, abs=ROUND)
    assert pi.integral == pytest.approx(1.0 + 2.0, abs=ROUND)


@pytest.mark.parametrize("kwargs, match", [
    ({"anti_windup": "none"}, "anti_windup"),
    ({"out_min": 1.0, "out_max": 1.0}, "out_min < out_max"),
])
def test_bad_controller_settings_are_rejected(kwargs, match):
    args = {"kp": 1.0, "ki": 1.0, "out_min": -1.0, "out_max": 1.0, "dt": 0.1, **kwargs}
    with pytest.raises(ValueError, match=match):
        PIController(**args)


def test_cascade_controllers_take_their_limits_from_the_config():
    cfg = load_config("half_ev", {"speed_pi": {"current_limit": 80.0},
                                  "current_pi": {"duty_limit": 0.9}})
    spi = speed_controller(cfg["speed_pi"], 1e-3)
    cpi = current_controller(cfg["current_pi"], 1e-4)
    assert spi.update(1e6) == 80.0 and spi.update(-1e9) == -80.0
    assert cpi.update(1e6) == 0.9 and cpi.update(-1e9) == -0.9
    # Gains from config/half_ev.yaml: speed Kp 60, Ki 400 at 1 kHz
    fresh = speed_controller(cfg["speed_pi"], 1e-3)
    assert fresh.update(0.5) == pytest.approx(30.0, abs=ROUND)
    assert fresh.integral == pytest.approx(400.0 * 1e-3 * 0.5, abs=ROUND)
