# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Three-wheeler layout (paper 2): loads, open differential, coast-down, closed-loop drive.

Expectations come from outside the kernel: the statics module's normal
reactions, an independent rigid-rolling coast-down integrated with
scipy's solve_ivp, and the symmetry of an ideal open differential.
"""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from halfev_ros.config.params import load_config, loop_ratio
from halfev_ros.config.scenario import Scenario
from halfev_ros.contract import PLANT_STATE_LABELS
from halfev_ros.model.control.pi import current_controller, speed_controller
from halfev_ros.model.offline import CurrentRecord, PiArrays, plant_arrays, run_current_ticks
from halfev_ros.model.plant import kernel as K
from halfev_ros.model.plant import layout as L
from halfev_ros.model.plant.system import Plant, steady_state
from halfev_ros.model.statics import normal_reactions

KMH = 1.0 / 3.6


@pytest.fixture(scope="module")
def config():
    return load_config("three_wheeler")


@pytest.fixture(scope="module")
def vals(config):
    return config["plant"]


def closed_loop(config, scenario, duration=None, y0=None):
    """Plant + speed PI + current PI + commutation, as the offline runner closes them.

    Returns (t [s], plant_state rows, labels, plant). Kept here so these tests
    exercise the compiled loop without depending on the runner's output format.
    """
    vals = config["plant"]
    plant = Plant(vals)
    if y0 is not None:
        plant.y[:] = y0
    n_ratio = loop_ratio(vals)
    speed_dt = n_ratio * plant.dt
    spi = speed_controller(config["speed_pi"], speed_dt)
    cpi = current_controller(config["current_pi"], plant.dt)
    n_speed = int(round((duration or scenario.duration) / speed_dt))
    labels = plant.state_labels
    rows = np.zeros((n_speed, len(labels)))
    t = np.arange(n_speed) * speed_dt
    dummy_i = np.zeros(1, dtype=np.int64)
    dummy_c = np.zeros((1, 3))
    dummy_d = np.zeros(1)
    dummy_g = np.zeros((1, 6))
    record = CurrentRecord(dummy_i, dummy_c, dummy_d, dummy_g, False)
    r = vals["wheel_radius"]
    for j in range(n_speed):
        k0 = j * n_ratio
        road, slope, wind, load = scenario.environment(t[j])
        plant.set_environment(road, slope, wind, load)
        rows[j] = plant.state_values()
        i_ref = spi.update(scenario.speed_ref(t[j]) / r - plant.y[L.Y_W])
        run_current_ticks(plant_arrays(plant), PiArrays(cpi.state, cpi.p), i_ref, k0, n_ratio,
                          plant.period_ns, record, 0)
        plant.tick_index = k0 + n_ratio
    assert np.all(np.isfinite(rows))
    return t, rows, labels, plant


def col(rows, labels, name):
    return rows[:, labels.index(name)]


def test_config_holds_paper_2_vehicle(vals):
    assert vals["vehicle_layout"] == "three_wheeler"
    assert ((vals["mass"], vals["drag_coefficient"], vals["frontal_area"], vals["air_density"])
            == (300.0, 0.3, 2.43, 1.225))
    assert vals["cog_to_front"] + vals["cog_to_rear"] == pytest.approx(2.6)
    assert (vals["cog_to_front"], vals["cog_height"], vals["wheel_inertia"]) == (1.6, 0.8, 0.3)
    assert (vals["wheel_radius"], vals["rolling_resistance"]) == (0.25, 0.02)


def test_plant_api_labels_values_and_joints(vals):
    plant = Plant(vals)
    labels = plant.state_labels
    assert labels[:len(PLANT_STATE_LABELS)] == PLANT_STATE_LABELS
    assert len(set(labels)) == len(labels)
    for wheel in ("front", "rear_left", "rear_right"):
        for q in ("tire_force", "wheel_speed", "wheel_rpm"):
            assert f"{q}_{wheel}" in labels
    assert "normal_load_rear_left" in labels and "normal_load_rear_right" in labels
    assert plant.wheel_names == ("front_wheel", "rear_left_wheel", "rear_right_wheel")
    plant.y[L.Y_V] = 10.0
    plant.y[L.Y_W] = 41.0
    plant.y[L.Y_WD] = 1.0
    plant.y[L.Y_WF] = 39.0
    plant.y[L.Y_IA] = 20.0
    plant.y[L.Y_IB] = -20.0
    plant.y[L.Y_THETA] = 0.1 / vals["gear_ratio"]   # sector 1: A high, B low
    values = plant.state_values()
    assert len(values) == len(labels)
    get = dict(zip(labels, values, strict=False))
    assert get["wheel_speed_rear_left"] == pytest.approx(40.0)
    assert get["wheel_speed_rear_right"] == pytest.approx(42.0)
    assert get["wheel_speed_front"] == pytest.approx(39.0)
    assert get["wheel_rpm_rear_right"] == pytest.approx(42.0 * 60.0 / (2.0 * math.pi))
    assert get["motor_speed"] == pytest.approx(vals["gear_ratio"] * 41.0)
    # pair torque of the flat tops: Kb*I = 2*Ke*I at the motor shaft, G times that at the carrier
    assert get["motor_shaft_torque"] == pytest.approx(2.0 * vals["emf_constant"] * 20.0)
    assert get["motor_torque"] == pytest.approx(vals["gear_ratio"] * get["motor_shaft_torque"])
    assert get["tire_force"] == pytest.approx(get["tire_force_rear_left"]
                                              + get["tire_force_rear_right"])
    assert get["normal_load_rear"] == pytest.approx(get["normal_load_rear_left"]
                                                    + get["normal_load_rear_right"])
    pos, vel, eff = plant.wheel_joint_state()
    assert vel == pytest.approx([39.0, 40.0, 42.0])
    assert eff == pytest.approx([0.0, 0.5 * get["motor_torque"], 0.5 * get["motor_torque"]])
    assert len(pos) == 3


def test_half_ev_plant_api_unchanged():
    plant = Plant(load_config("half_ev")["plant"])
    assert plant.state_labels == PLANT_STATE_LABELS
    assert plant.wheel_names == ("front_wheel",)
    assert len(plant.state_values()) == len(PLANT_STATE_LABELS)


@pytest.mark.parametrize("slope_deg", [0.0, 5.0, -8.0, 15.0])
def test_loads_held_at_rest_on_a_slope_match_statics(vals, slope_deg):
    """At rest, held by the driven rear wheels, the loads are paper 2's static reactions."""
    slope = math.radians(slope_deg)
    plant = Plant(vals)
    plant.set_environment("dry", slope, 0.0)
    labels = plant.state_labels

    def accel(w_carrier):
        plant.y[L.Y_W] = w_carrier
        return plant.state_values()[labels.index("acceleration")]

    # the rear-wheel creep speed at which the tire forces hold the vehicle (V = 0, dV/dt = 0)
    w_hold = 0.0 if slope_deg == 0.0 else brentq(accel, -0.5, 0.5, xtol=1e-15)
    accel(w_hold)
    get = dict(zip(labels, plant.state_values(), strict=False))
    assert abs(get["acceleration"]) < 1e-9
    expect = normal_reactions(vals["mass"], vals["cog_to_front"] + vals["cog_to_rear"],
                              vals["cog_to_front"], vals["cog_height"], slope, vals["gravity"])
    assert get["normal_load_front"] == pytest.approx(expect.front, rel=1e-9)
    assert get["normal_load_rear_left"] == pytest.approx(expect.rear, rel=1e-9)
    assert get["normal_load_rear_right"] == pytest.approx(expect.rear, rel=1e-9)
    assert get["tire_force"] == pytest.approx(vals["mass"] * vals["gravity"] * math.sin(slope),
                                              abs=1e-6)
    assert get["tire_force_front"] == 0.0


def test_zero_speed_hold_on_a_slope_settles_to_static_loads(config):
    """Closed loop from rest with a zero speed reference on a 6 degree slope: the drive
    holds the vehicle and the per-wheel loads settle to the static reactions."""
    vals = config["plant"]
    slope = math.radians(6.0)
    sc = Scenario({"scenario": {"name": "hold", "segments": [
        {"duration": 1.5, "hold": 0.0, "slope": slope}]}})
    t, rows, labels, _ = closed_loop(config, sc)
    expect = normal_reactions(vals["mass"], vals["cog_to_front"] + vals["cog_to_rear"],
                              vals["cog_to_front"], vals["cog_height"], slope, vals["gravity"])
    end = t >= 1.2
    assert np.max(np.abs(col(rows, labels, "vehicle_speed")[end])) < 0.01          # m/s: held
    assert np.max(np.abs(col(rows, labels, "acceleration")[end])) < 0.02          # m/s^2
    for name, value in (("normal_load_front", expect.front),
                        ("normal_load_rear_left", expect.rear),
                        ("normal_load_rear_right", expect.rear)):
        np.testing.assert_allclose(col(rows, labels, name)[end], value, rtol=2e-3)


def test_straight_run_rear_wheels_equal_and_differential_recentres(config):
    """Open differential on a symmetric road: equal rear speeds and forces; a speed
    difference imposed at the start decays while the drive torque stays split equally."""
    sc = Scenario({"scenario": {"name": "run", "segments": [
        {"duration": 1.5, "ramp_kmh": [0.0, 10.0], "ramp_time": 1.5}]}})
    t, rows, labels, plant = closed_loop(config, sc)
    left = col(rows, labels, "wheel_speed_rear_left")
    right = col(rows, labels, "wheel_speed_rear_right")
    assert np.max(left) > 5.0                                             # rad/s: it did drive
    np.testing.assert_array_equal(left, right)
    np.testing.assert_array_equal(col(rows, labels, "tire_force_rear_left"),
                                  col(rows, labels, "tire_force_rear_right"))
    np.testing.assert_allclose(col(rows, labels, "wheel_speed"), 0.5 * (left + right), rtol=1e-12)
    # the free front wheel rolls with the vehicle: tiny braking slip from its rolling resistance
    v = col(rows, labels, "vehicle_speed")
    wf = col(rows, labels, "wheel_speed_front")
    late = t > 0.5
    np.testing.assert_allclose(wf[late] * config["plant"]["wheel_radius"], v[late], rtol=5e-3)

    y0 = steady_state(config["plant"], 5.0)[0]
    y0[L.Y_WD] = 2.0                                  # right wheel 4 rad/s faster
    sc = Scenario({"scenario": {"name": "cruise", "initial": {"speed": 5.0},
                                "segments": [{"duration": 0.3, "hold": 5.0}]}})
    t, rows, labels, plant = closed_loop(config, sc, y0=y0)
    diff = col(rows, labels, "wheel_speed_rear_right") - col(rows, labels, "wheel_speed_rear_left")
    assert diff[0] == pytest.approx(4.0)
    assert abs(diff[-1]) < 1e-3 * abs(diff[0])
    assert np.all(np.diff(np.abs(diff)) <= 1e-9)                          # decays monotonically
    _, _, efforts = plant.wheel_joint_state()
    assert efforts[1] == efforts[2] and efforts[0] == 0.0


def test_coast_down_matches_drag_and_rolling(vals):
    """Coasting with the inverter off: the speed follows an independent rigid-rolling model
    (M + J/r^2) dV/dt = -0.5 rho Cd A V^2 - f_r (m g - lift) - B_carrier V / r^2."""
    v0 = 40.0 * KMH
    plant = Plant(vals, steady_state(vals, v0)[0])
    plant.y[L.Y_IA:L.Y_IC + 1] = 0.0                    # currents off: the motor floats
    plant.set_environment("dry", 0.0, 0.0)
    gates = np.zeros(6)
    times = np.arange(0.0, 10.01, 0.5)
    speeds = [plant.y[L.Y_V]]
    for a, b in zip(times[:-1], times[1:], strict=False):
        K.advance(plant.y, plant.p, plant.env, gates, a, b - a)
        speeds.append(plant.y[L.Y_V])
    # the back-EMF stays below the bus: no current
    assert np.all(plant.y[L.Y_IA:L.Y_IC + 1] == 0.0)

    g_r = vals["gear_ratio"]
    r = vals["wheel_radius"]
    inertia = (g_r ** 2 * vals["motor_inertia"] + vals["driveshaft_inertia"]
               + 3.0 * vals["wheel_inertia"])
    m_eff = vals["mass"] + inertia / r ** 2
    friction = g_r ** 2 * vals["viscous_friction"] / r ** 2
    q = 0.5 * vals["air_density"] * vals["frontal_area"]

    def rhs(_, y):
        v = y[0]
        drag = q * vals["drag_coefficient"] * v * v
        lift = q * vals["lift_coefficient"] * v * v
        rolling = vals["rolling_resistance"] * (vals["mass"] * vals["gravity"] - lift)
        return [-(drag + rolling + friction * v) / m_eff]

    ref = solve_ivp(rhs, (0.0, times[-1]), [v0], t_eval=times, rtol=1e-10, atol=1e-12).y[0]
    assert ref[-1] < 0.75 * v0                           # a real slow-down, not a trivial check
    # measured 2.6e-4: the tire slip and the smoothed rolling sign are not in the reference
    np.testing.assert_allclose(speeds, ref, rtol=1e-3)


def test_drive_scenario_tracks_from_rest(config):
    """config/scenarios/three_wheeler_drive.yaml: from rest to 40 km/h, hold, slope, decelerate."""
    sc = Scenario.load("three_wheeler_drive")
    assert sc.initial_speed == 0.0
    t, rows, labels, plant = closed_loop(config, sc)
    r = config["plant"]["wheel_radius"]
    vw = col(rows, labels, "wheel_speed") * r
    vref = np.array([sc.speed_ref(x) for x in t])
    for seg in sc.segments:
        settled = (t >= seg.start + seg.ramp_time + 1.0) & (t < seg.start + seg.duration)
        assert np.max(np.abs(vw[settled] - vref[settled])) < 0.1 * KMH, seg.name
    v = col(rows, labels, "vehicle_speed")
    assert np.max(v) < 40.5 * KMH                        # no significant overshoot
    slope = [s for s in sc.segments if s.name == "slope"][0]
    on_slope = (t > slope.start + 1.0) & (t < slope.start + slope.duration)
    level = (t > slope.start - 2.0) & (t < slope.start)
    # climbing moves load to the rear and needs more rear force
    assert np.mean(col(rows, labels, "normal_load_rear_left")[on_slope]) > np.mean(
        col(rows, labels, "normal_load_rear_left")[level])
    force = col(rows, labels, "tire_force")
    assert np.mean(force[on_slope]) > 2.0 * np.mean(force[level])
    assert np.max(np.abs(col(rows, labels, "slip"))) < 0.05
    assert plant.y[L.E_REGEN] > 0.0                     # the deceleration regenerates
    assert abs(v[-1]) < 0.05
