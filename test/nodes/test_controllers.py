# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Discrete PI controllers: limits, clamping and back-calculation anti-windup; lockstep pairing.

Every expected sequence is stepped by hand from the law in
:mod:`halfev_ros.model.control.pi`'s docstring (forward-Euler integrator, output
uses the integral of the previous samples). Values are exact binary-friendly
numbers where possible, so the tolerance only covers float rounding. The
controller nodes' pairing of their inputs into ticks
(:mod:`halfev_ros.nodes.lockstep`) is checked against the contract's rule,
the n-th message of every input topic forms tick n, for any order of arrival.
"""

import numpy as np
import pytest

from halfev_ros.config.params import load_config
from halfev_ros.model.control.pi import PIController, current_controller, speed_controller
from halfev_ros.nodes.lockstep import Lockstep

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
    for e, u in zip(errors, outs, strict=False):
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


def _arrivals(rng, topics):
    """The messages of ``topics`` ({name: values}) in a random order that keeps each topic's."""
    order = [name for name, values in topics.items() for _ in values]
    rng.shuffle(order)
    nth = dict.fromkeys(topics, 0)
    for name in order:
        yield name, topics[name][nth[name]]
        nth[name] += 1


@pytest.mark.parametrize("seed", range(5))
def test_lockstep_pairs_the_nth_messages_whatever_the_order_of_arrival(seed):
    rng = np.random.default_rng(seed)
    hall, duty = list(range(100, 160)), [k / 64 for k in range(60)]
    ticks = []
    pairing = Lockstep(lambda code, u: ticks.append((code, u)), ("hall", "duty"))
    put = {name: pairing.input(name) for name in ("hall", "duty")}
    n_hall = n_duty = 0
    for name, value in _arrivals(rng, {"hall": hall, "duty": duty}):
        put[name](value)
        n_hall += name == "hall"
        n_duty += name == "duty"
        # a tick runs as soon as both of its messages are there, and only then
        assert pairing.tick == len(ticks) == min(n_hall, n_duty)
        assert pairing.lengths() == (n_hall - len(ticks), n_duty - len(ticks))
    assert ticks == list(zip(hall, duty, strict=False))
    assert pairing.pending() == {}


@pytest.mark.parametrize("seed", range(5))
def test_lockstep_takes_the_slower_topic_before_every_ratio_th_tick(seed):
    rng = np.random.default_rng(seed)
    ratio, n = 4, 40
    hall, currents = list(range(n)), [(float(k), -float(k), 0.0) for k in range(n)]
    refs = [1000.0 + m for m in range(n // ratio)]
    state = {"ref": None}
    ticks = []
    pairing = Lockstep(lambda code, i: ticks.append((code, i, state["ref"])),
                       ("hall", "phase_currents"),
                       held=("current_ref", ratio, lambda ref: state.update(ref=ref)))
    put = {name: pairing.input(name) for name in ("hall", "phase_currents", "current_ref")}
    for name, value in _arrivals(rng, {"hall": hall, "phase_currents": currents,
                                       "current_ref": refs}):
        put[name](value)
        assert pairing.tick == len(ticks)
    assert ticks == [(hall[k], currents[k], refs[k // ratio]) for k in range(n)]


def test_lockstep_tick_waits_for_its_slower_input():
    ticks = []
    pairing = Lockstep(lambda a, b: ticks.append((a, b)), ("hall", "phase_currents"),
                       held=("current_ref", 2, lambda ref: ticks.append(("ref", ref))))
    hall, currents, ref = (pairing.input(n) for n in ("hall", "phase_currents", "current_ref"))
    hall(1)
    currents(10)
    assert ticks == [] and pairing.ready("hall", "phase_currents")   # tick 0 needs a current_ref
    ref(5.0)
    hall(2)
    currents(20)
    hall(3)
    currents(30)
    assert ticks == [("ref", 5.0), (1, 10), (2, 20)] and pairing.pending() == {"hall": 1,
                                                                              "phase_currents": 1}
    ref(6.0)
    assert ticks[-2:] == [("ref", 6.0), (3, 30)] and pairing.tick == 3


def test_lockstep_primed_value_is_tick_0s_and_waits_for_nobody():
    """speed_pi behind traction: tick 0's limiter current is given before any message. A
    node primed and idle (started by hand long before the plant) has nothing waiting, so
    its watchdog does not run; once a tick's first input is there it does."""
    ticks = []
    pairing = Lockstep(lambda a, b, c: ticks.append((a, b, c)),
                       ("wheel_speed", "speed_ref", "traction_ref"))
    speed, ref, applied = (pairing.input(n) for n in ("wheel_speed", "speed_ref",
                                                      "traction_ref"))
    pairing.prime("traction_ref", 0.0)
    assert pairing.pending() == {} and pairing.lengths() == (0, 0, 1)
    speed(1.0)
    assert pairing.pending() == {"wheel_speed": 1}
    ref(2.0)
    assert ticks == [(1.0, 2.0, 0.0)] and pairing.pending() == {}
    speed(3.0)
    ref(4.0)   # tick 1 waits for the limiter's current of tick 0: it counts now
    assert pairing.pending() == {"wheel_speed": 1, "speed_ref": 1}
    applied(5.0)
    assert ticks[-1] == (3.0, 4.0, 5.0) and pairing.tick == 2


@pytest.mark.parametrize("seed", range(5))
def test_lockstep_pairs_three_topics_whatever_the_order_of_arrival(seed):
    """The commutation node with the overlap law: hall, duty and phase_currents per tick."""
    rng = np.random.default_rng(seed)
    n = 50
    values = {"hall": list(range(n)), "duty": [k / 64 for k in range(n)],
              "phase_currents": [(float(k), -float(k), 0.0) for k in range(n)]}
    ticks = []
    pairing = Lockstep(lambda *tick: ticks.append(tick), tuple(values))
    put = {name: pairing.input(name) for name in values}
    seen = dict.fromkeys(values, 0)
    for name, value in _arrivals(rng, values):
        put[name](value)
        seen[name] += 1
        # a tick runs as soon as all three of its messages are there, and only then
        assert pairing.tick == len(ticks) == min(seen.values())
        assert pairing.lengths() == tuple(seen[t] - len(ticks) for t in values)
    assert ticks == list(zip(*values.values(), strict=False))
    assert pairing.pending() == {}


def test_lockstep_with_three_topics_takes_the_slower_one_every_ratio_th_tick():
    ticks = []
    pairing = Lockstep(lambda a, b, c: ticks.append((a, b, c)), ("hall", "duty", "phase_currents"),
                       held=("current_ref", 2, lambda ref: ticks.append(("ref", ref))))
    hall, duty, cur, ref = (pairing.input(n) for n in ("hall", "duty", "phase_currents",
                                                       "current_ref"))
    hall(1)
    duty(-1)
    cur(10)
    assert ticks == [] and pairing.ready("hall", "duty", "phase_currents")  # tick 0: a ref
    ref(5.0)
    for k in (2, 3):
        cur(10 * k)
        duty(-k)
        hall(k)
    assert ticks == [("ref", 5.0), (1, -1, 10), (2, -2, 20)]
    assert pairing.pending() == {"hall": 1, "duty": 1, "phase_currents": 1}
    ref(6.0)
    assert ticks[-2:] == [("ref", 6.0), (3, -3, 30)] and pairing.tick == 3


def test_lockstep_refuses_unknown_topics():
    pairing = Lockstep(lambda a, b: None, ("wheel_speed", "speed_ref"))
    with pytest.raises(KeyError, match="duty"):
        pairing.input("duty")
    with pytest.raises(ValueError, match="two distinct"):
        Lockstep(lambda a, b: None, ("hall", "hall"))
