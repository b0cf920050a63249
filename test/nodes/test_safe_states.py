# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Safe states that are safe, and transitions from outside that do what their state means.

Through the standard ChangeState service from a context of its own (what ``ros2
lifecycle set`` does) in the middle of a lockstep run: an inactive current_pi opens the
bridge within one tick (the motor coasts: its current decays, the car slows by its road
load only, compared with the road-load formula of docs/model.md), its status says WARN;
a plant shut down ends the run (exit status 1, the reason in the bag); a current_pi
cleaned up ends the run at once saying why.
"""

import math
import time

import numpy as np
import pytest
from test_lifecycle import _operate

from halfev_ros.config.params import load_config
from halfev_ros.config.scenario import Scenario
from halfev_ros.graph.inprocess import InProcessGraph
from halfev_ros.graph.params import node_parameters, recorder_parameters
from halfev_ros.io import bag

pytestmark = pytest.mark.graph


def _graph(tmp_path, ns, duration):
    sc = Scenario.load("short_test")
    cfg = load_config(sc.vehicle)
    params = node_parameters(cfg, sc, duration=duration, record=True)
    out = str(tmp_path / "bag")
    graph = InProcessGraph([(ns, params)], [(ns, recorder_parameters(cfg, sc, out))])
    return graph, out, cfg


def _node(graph, name):
    return next(n for n in graph.nodes if n.get_name() == name)


def _at_tick(plant, tick):
    return lambda: plant.tick >= tick


def _state(out, ns):
    arr = bag.read_arrays(out, f"{ns}/plant_state")
    return {label: arr.data[:, i] for i, label in enumerate(arr.labels)}, arr.time_ns


def _road_load_deceleration(cfg, v):
    """m/s^2 of a coasting car at speed ``v`` [m/s] (docs/model.md: aerodynamic drag with the
    head wind, rolling resistance of both axles under the lift), effective mass with the
    wheel inertia."""
    p = cfg["plant"]
    vw = 10.0 / 3.6   # short_test's head wind
    q = 0.5 * p["air_density"] * p["frontal_area"] * (v + vw) ** 2
    drag, lift = p["drag_coefficient"] * q, p["lift_coefficient"] * q
    rolling = p["rolling_resistance"] * (p["mass"] * p["gravity"] - lift)
    m_eff = p["mass"] + p["wheel_inertia"] / p["wheel_radius"] ** 2
    return (drag + rolling) / m_eff


def test_inactive_current_pi_opens_the_bridge_and_the_car_only_coasts(tmp_path):
    ns = "/ss_open"
    graph, out, cfg = _graph(tmp_path, ns, 1.0)
    plant, cpi = graph.plants[0], _node(graph, "current_pi")
    steps = [(_at_tick(plant, 2000), f"{ns}/current_pi", "deactivate"),
             (_at_tick(plant, 8000), f"{ns}/current_pi", "activate")]
    try:
        operator, answers, ready = _operate(steps)
        assert ready.wait(60)
        failed = graph.spin(wall_limit=300)
        operator.join(timeout=60)
        assert not failed, [n.failure for n in failed]
        assert [a[2] for a in answers] == [True, True], answers
        status = cpi.guard.status()
    finally:
        graph.shutdown()
    duty = bag.read_arrays(out, f"{ns}/duty").data.ravel()
    gates = bag.read_arrays(out, f"{ns}/gates").data
    off = np.flatnonzero(np.isnan(duty))
    k0, k1 = off[0], off[-1] + 1
    assert len(off) == k1 - k0 > 3000   # one span, the request's tick on
    # the first inactive tick is the transition's (named, with its tick): within one tick
    names = [t for t in cpi.run_transitions if t.startswith("deactivate")]
    assert len(names) == 1 and names[0].startswith(f"deactivate at tick {k0},"), names
    # ... and every switch is off on every tick of the span
    assert np.all(gates[k0:k1] == 0.0) and np.all(np.isfinite(duty[:k0]))
    st, t = _state(out, ns)
    i_pair, v = st["pair_current"], st["vehicle_speed"]
    limit = cfg["speed_pi"]["current_limit"]
    # speed-loop ticks inside the span (plant_state every 10 current ticks)
    s0, s1 = int(math.ceil(k0 / 10)) + 5, k1 // 10   # 5 ms after the bridge opened
    # inactive: no current beyond what the motor carried at the transition, tick by tick
    # (plant_state comes every 10 ticks: its sample before k0 can be up to 9 ticks old,
    # on a current still rising with the speed ramp)
    currents = bag.read_arrays(out, f"{ns}/phase_currents").data
    at_transition = np.max(np.abs(currents[k0]))
    assert np.max(np.abs(currents[k0:k1])) <= at_transition + 1.0, at_transition
    # after the activation speed_pi asks the limit to win the lost speed back, to the end.
    # At the limit the current sits about 3 % above it in any run (launch_limit: 621 A for
    # 600 A): the PI on the incoming phase reads about 0 A at each commutation and its
    # integral makes up for those dips on the rest of the sector. The re-activation itself
    # is bumpless: its first 20 ms stay within that plateau of the run's last 100 ms
    a0 = int(math.ceil(k1 / 10))
    plateau = np.max(np.abs(i_pair[-100:]))
    current_ref = bag.read_arrays(out, f"{ns}/current_ref").data.ravel()
    assert np.all(current_ref[-100:] == limit)   # the plateau is the one at the limit
    assert np.max(np.abs(i_pair[a0:a0 + 20])) <= plateau + 1.0, (i_pair[a0:a0 + 20], plateau)
    assert plateau <= 1.05 * limit
    # the line back-EMF stays below the DC voltage: no diode conducts, the current is gone
    w = st["wheel_speed"][s0:s1]
    assert np.max(2 * cfg["plant"]["emf_constant"] * w) < cfg["plant"]["dc_voltage"]
    assert np.max(np.abs(currents[k0 + 50:k1])) < 1e-6
    assert np.max(np.abs(st["motor_torque"][s0:s1])) < 1e-3
    # the car coasts: its deceleration is the road load's (within 10 %), no braking
    decel = -(v[s1] - v[s0]) / (t[s1] - t[s0]) * 1e9
    expected = _road_load_deceleration(cfg, 0.5 * (v[s0] + v[s1]))
    assert abs(decel - expected) < 0.1 * expected, (decel, expected)
    # current_pi said so on /diagnostics, and the bag holds it
    assert status.level == b"\x01" and "ticks answered inactive (duty NaN" in status.message
    from diagchecks import last_status, rosbags_statuses
    rec = last_status(rosbags_statuses(out, "/diagnostics"), f"halfev{ns}/current_pi")
    assert rec.level == 1 and f"deactivate at tick {k0}" in rec.message, rec.message
    assert int(rec.values["inactive_ticks"]) == k1 - k0


def test_plant_shutdown_ends_the_run_with_exit_status_1_and_the_reason(tmp_path):
    ns = "/ss_shut"
    graph, out, _ = _graph(tmp_path, ns, 1.0)
    plant = graph.plants[0]
    try:
        operator, answers, ready = _operate([(_at_tick(plant, 3000), f"{ns}/plant",
                                              "shutdown")])
        assert ready.wait(60)
        failed = graph.spin(wall_limit=300)
        operator.join(timeout=60)
        assert answers[0][2], answers
        assert failed == [plant] and plant.exit_code == 1
        assert plant.tick < plant.n_ticks
        assert plant._state_machine.current_state[1] == "finalized"
        assert "was shut down during the run (from outside, tick" in plant.failure
    finally:
        graph.shutdown()
    from diagchecks import last_status, rosbags_statuses
    rec = last_status(rosbags_statuses(out, "/diagnostics"), f"halfev{ns}/plant")
    assert rec.level == 2 and "shut down during the run" in rec.message, rec.message
    n = len(bag.read_arrays(out, f"{ns}/gates").data)
    assert 3000 <= n < 9000   # the run ended where the plant stopped


def test_current_pi_cleaned_up_ends_the_run_at_once_saying_why(tmp_path):
    ns = "/ss_clean"
    graph, out, _ = _graph(tmp_path, ns, 1.0)
    plant, cpi = graph.plants[0], _node(graph, "current_pi")
    when = {}

    def cleaned():
        when["t"] = time.monotonic()
        return True
    steps = [(_at_tick(plant, 2000), f"{ns}/current_pi", "deactivate"),
             (cleaned, f"{ns}/current_pi", "cleanup")]
    try:
        operator, answers, ready = _operate(steps)
        assert ready.wait(60)
        failed = graph.spin(wall_limit=300)
        operator.join(timeout=60)
        ended = time.monotonic()
        assert [a[2] for a in answers] == [True, True], answers
        assert cpi in failed and cpi.exit_code == 1
        assert "was cleaned up during the run (from outside): its outputs are gone" in \
            cpi.failure
        assert ended - when["t"] < 5.0   # not a partner's 10 s input timeout
        assert plant.tick < plant.n_ticks
    finally:
        graph.shutdown()


def test_every_diagnostics_stamp_is_sim_time(tmp_path):
    """One clock on /diagnostics: the plant's statuses and the controllers' are all stamped
    in sim time (the plant used to stamp wall time, ~1.8e9 s), each near its log time."""
    ns = "/ss_clock"
    graph, out, _ = _graph(tmp_path, ns, 0.3)
    try:
        failed = graph.spin(wall_limit=300)
        assert not failed, [n.failure for n in failed]
    finally:
        graph.shutdown()
    from diagchecks import rosbags_statuses
    statuses = rosbags_statuses(out, "/diagnostics")
    names = {st.name for _, _, st in statuses}
    assert {f"halfev{ns}/plant", f"halfev{ns}/current_pi"} <= names, names
    for log_ns, stamp_ns, st in statuses:
        assert 0 <= stamp_ns <= 300_000_000, (st.name, stamp_ns)
        assert abs(stamp_ns - log_ns) <= 2_000_000, (st.name, stamp_ns, log_ns)
