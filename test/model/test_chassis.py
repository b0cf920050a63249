# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Half-vehicle chassis: axle loads, load transfer, aerodynamics and a coast-down.

Expected values are worked out by hand (numbers in the comments) or come from
an independent integration of the one-mass coast-down equation with scipy.
"""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from halfev_ros.config.params import load_config
from halfev_ros.model.plant import chassis as CH
from halfev_ros.model.plant import kernel as K
from halfev_ros.model.plant import layout
from halfev_ros.model.plant import tire as T
from halfev_ros.model.plant.system import Plant, steady_state

# Reference car, docs/model.md sec. 6
M, G, LF, LR, H = 600.0, 9.81, 1.0, 1.2, 0.55
L = LF + LR
RHO, CX, CZ, S = 1.225, 0.35, 0.10, 1.8
MU_RR, R, J, B = 0.012, 0.28, 1.5, 0.01
KMH = 1 / 3.6


def test_static_axle_loads_by_hand():
    # Fvf = M g lr / l = 600*9.81*1.2/2.2 = 3210.545 N; Fvr = 5886 - 3210.545 = 2675.455 N
    car = CH.HalfVehicleChassis(M, LF, LR, H, CX, CZ, S, RHO, MU_RR, G)
    fvf, fvr = car.axle_loads()
    assert fvf == pytest.approx(3210.545454545, rel=1e-10)
    assert fvr == pytest.approx(2675.454545455, rel=1e-10)
    assert CH.static_front_load(M, G, 0.0, LF, LR, 0.0) == pytest.approx(3210.545454545, rel=1e-10)
    # 3 deg slope and 50 N lift:
    # (5886*cos(3 deg) - 50)*1.2/2.2 = (5877.933 - 50)*0.545455 = 3178.873 N
    expected = (M * G * 0.9986295347545738 - 50.0) * 1.2 / 2.2
    assert expected == pytest.approx(3178.873, abs=1e-3)
    assert (CH.static_front_load(M, G, math.radians(3.0), LF, LR, 50.0)
            == pytest.approx(expected, rel=1e-12))


def test_load_transfer_term_by_hand():
    # A net ground force Ftx - Frr_rear = 1000 N moves h*F/l = 0.55*1000/2.2 = 250 N to the rear.
    car = CH.HalfVehicleChassis(M, LF, LR, H, CX, CZ, S, RHO, MU_RR, G)
    fvf, fvr = car.axle_loads(ground_force=1000.0)
    assert fvf == pytest.approx(3210.545454545 - 250.0, rel=1e-10)
    assert fvr == pytest.approx(2675.454545455 + 250.0, rel=1e-10)
    fvf, _ = car.axle_loads(ground_force=-400.0)         # braking: 100 N to the front
    assert fvf == pytest.approx(3210.545454545 + 100.0, rel=1e-10)


def test_aero_forces_by_hand():
    # Vv = 80 km/h = 22.222 m/s, head wind 10 km/h = 2.778 m/s: relative 25 m/s,
    # q*S = 0.5*1.225*625*1.8
    # = 689.0625 N; drag = 0.35*689.0625 = 241.172 N; lift = 0.10*689.0625 = 68.906 N
    drag, lift = CH.aero_forces(RHO, CX, CZ, S, 80 * KMH, 10 * KMH)
    assert drag == pytest.approx(241.171875, rel=1e-12)
    assert lift == pytest.approx(68.90625, rel=1e-12)
    # A tail wind faster than the car pushes it forward: relative -2 m/s
    drag, lift = CH.aero_forces(RHO, CX, CZ, S, 3.0, -5.0)
    assert drag == pytest.approx(-0.35 * 0.5 * 1.225 * 1.8 * 4.0, rel=1e-12)
    assert lift == pytest.approx(0.10 * 0.5 * 1.225 * 1.8 * 4.0, rel=1e-12)


def front_load_residual(fvf, model, coeffs, slip, slope, lift, c_rr):
    """docs/model.md sec. 4 with Mv*dV/dt + Faex + Mv*g*sin = Ftx - Frr_rear substituted."""
    n = M * G * math.cos(slope) - lift
    ftx = T.tire_force(model, slip, fvf, coeffs)
    frr_rear = c_rr * (n - fvf)
    return fvf - (n * LR / L - H * (ftx - frr_rear) / L)


@pytest.mark.parametrize("model_name, road", [("pacejka89", "dry"), ("pacejka89", "wet"),
                                              ("bcde", "dry"), ("bcde", "snow")])
@pytest.mark.parametrize("slip, slope_deg, lift, c_rr", [
    (0.0, 0.0, 0.0, MU_RR),
    (0.02, 0.0, 60.0, MU_RR),
    (0.12, 3.0, 60.0, MU_RR),      # near the peak
    (-0.05, -4.0, 20.0, MU_RR),    # braking downhill: load moves to the front
    (0.6, 10.0, 0.0, -MU_RR),      # far past the peak, reversing rolling sign
])
def test_front_normal_load_solves_the_implicit_equation(model_name, road, slip, slope_deg, lift,
                                                        c_rr):
    model = T.TIRE_MODELS[model_name]
    coeffs = T.tire_coefficients(model_name, road)
    slope = math.radians(slope_deg)
    n = M * G * math.cos(slope) - lift
    args = (model, coeffs, slip, slope, lift, c_rr)
    for guess in (0.0, 1000.0, 5000.0):   # the answer must not depend on the start value
        fvf = CH.front_normal_load(model, coeffs, slip, M, G, math.cos(slope), LF, LR, H, lift,
                                   c_rr, guess)
        # The solver stops at a relative step of 1e-12 of N; the residual has slope ~1 in Fvf.
        assert abs(front_load_residual(fvf, *args)) < 1e-9 * n
        independent = brentq(lambda f: front_load_residual(f, *args), 1.0, n, xtol=1e-10)
        assert fvf == pytest.approx(independent, abs=1e-8 * n)
    if slip > 0:
        assert fvf < n * LR / L            # traction unloads the driven front axle
    elif slip < 0:
        assert fvf > n * LR / L


def test_plant_outputs_satisfy_the_load_transfer_formula():
    """evaluate(): Fvf from docs/model.md sec. 4 with the plant's own acceleration output."""
    cfg = load_config("half_ev")
    plant = Plant(cfg["plant"])
    slope = math.radians(3.0)
    plant.set_environment("wet", slope, 10 * KMH)
    plant.y[layout.Y_V] = 20.0
    plant.y[layout.Y_W] = 20.0 * 1.03 / R              # 3 % wheel overspeed: traction slip 0.029
    aux = plant.state_values()
    slots = (layout.AUX_SLIP, layout.AUX_TIRE_FORCE, layout.AUX_FZ_FRONT, layout.AUX_FZ_REAR,
             layout.AUX_DRAG, layout.AUX_LIFT, layout.AUX_ACCELERATION)
    names = ("slip", "tire_force", "fvf", "fvr", "drag", "lift", "acc")
    col = dict(zip(names, aux[list(slots)], strict=True))
    assert col["slip"] == pytest.approx(0.03 / 1.03, rel=1e-12)
    ground = M * col["acc"] + col["drag"] + M * G * math.sin(slope)
    fvf_model = (M * G * math.cos(slope) * LR - H * ground) / L - col["lift"] * LR / L
    assert col["fvf"] == pytest.approx(fvf_model, rel=1e-9)
    assert col["fvr"] == pytest.approx(M * G * math.cos(slope) - col["lift"] - col["fvf"],
                                       rel=1e-12)
    drag, lift = CH.aero_forces(RHO, CX, CZ, S, 20.0, 10 * KMH)
    assert col["drag"] == pytest.approx(drag, rel=1e-12)
    assert col["lift"] == pytest.approx(lift, rel=1e-12)


# --- coast-down ------------------------------------------------------------------------

WIND = 10 * KMH
V0 = 80 * KMH
COAST = 10.0   # s


@pytest.fixture(scope="module")
def coast():
    """Plant from 80 km/h with the pair current of steady driving, all switches off."""
    cfg = load_config("half_ev")
    vals = cfg["plant"]
    y0, i_pair, _ = steady_state(vals, V0, "dry", 0.0, WIND)
    assert i_pair > 20.0                              # the currents have something to decay from
    y0[layout.Y_W] = V0 / R                         # start without slip: no spin-down energy
    plant = Plant(vals, y0)
    plant.set_environment("dry", 0.0, WIND)
    gates = np.zeros(6)
    first = []
    for _ in range(20):                               # 2 ms tick by tick
        plant.tick(gates)
        first.append(plant.y[0:3].copy())
    t, v = [plant.time], [plant.y[layout.Y_V]]
    sums = [abs(plant.y[0:3].sum())]
    # the rest in 0.1 s pieces (the gates do not change, so one call integrates many ticks)
    for target in np.arange(1, int(round(COAST / 0.1)) + 1) * 0.1:
        K.advance(plant.y, plant.p, plant.env, gates, t[-1], target - t[-1])
        t.append(target)
        v.append(plant.y[layout.Y_V])
        sums.append(abs(plant.y[0:3].sum()))
    return {"y0": y0, "first": np.array(first), "t": np.array(t), "v": np.array(v),
            "sums": np.array(sums), "y": plant.y.copy()}


def test_coast_down_currents_decay_to_exactly_zero(coast):
    # With 300 V + EMF across 2*Lc = 0.6 mH the freewheeling pair current falls at ~0.8 A/us:
    # it is gone within the first tick and the phases then float at exactly zero current.
    np.testing.assert_array_equal(coast["first"][0], np.zeros(3))
    np.testing.assert_array_equal(coast["first"][-1], np.zeros(3))
    np.testing.assert_array_equal(coast["y"][0:3], np.zeros(3))
    assert coast["sums"].max() == 0.0


def test_coast_down_matches_independent_integration(coast):
    # (M + J/r^2) dV/dt = -(drag + mu_rr*(M g - lift) + B*V/r^2): front and rear rolling add up
    # to mu_rr times the total normal load whatever the load transfer; the wheel follows V/r.
    def rhs(_t, x):
        vr = x[0] + WIND
        drag = 0.5 * RHO * CX * S * vr * abs(vr)
        lift = 0.5 * RHO * CZ * S * vr * vr
        return [-(drag + MU_RR * (M * G - lift) + B * x[0] / R**2) / (M + J / R**2)]

    t = coast["t"]
    sol = solve_ivp(rhs, (0.0, t[-1]), [V0], t_eval=t, rtol=1e-11, atol=1e-12)
    drop = V0 - sol.y[0][-1]
    assert drop > 4.0                                  # a real coast-down, not a few mm/s
    # Left out of the one-mass equation: the slip (|lambda| ~ 3e-4 -> J/r^2*lambda*V/(M+J/r^2)
    # ~ 2e-4 m/s of wheel momentum) and the tire slip losses (~2 J -> ~2e-4 m/s). Tolerance
    # 1e-3 m/s = 0.02 % of the drop (measured: 2.3e-4 m/s). It fails if the drag or the rolling
    # resistance is off by 0.1 % (3e-3 and 1.1e-3 m/s) or the wheel inertia (J/r^2 = 3 % of M)
    # is left out (0.13 m/s).
    np.testing.assert_allclose(coast["v"], sol.y[0], atol=1e-3, rtol=0)


def test_coast_down_energy_goes_to_the_road_losses(coast):
    y, y0 = coast["y"], coast["y0"]
    ke0 = 0.5 * M * y0[layout.Y_V] ** 2 + 0.5 * J * y0[layout.Y_W] ** 2
    ke1 = 0.5 * M * y[layout.Y_V] ** 2 + 0.5 * J * y[layout.Y_W] ** 2
    mag0 = 0.5 * 0.3e-3 * np.sum(y0[0:3] ** 2)
    losses = sum(y[i] for i in (layout.E_COPPER, layout.E_VISCOUS, layout.E_AERO,
                                layout.E_ROLL_FRONT, layout.E_ROLL_REAR, layout.E_SLIP,
                                layout.E_POTENTIAL))
    # Kinetic + magnetic energy lost = losses - DC energy (the decaying current feeds the bus).
    # Both sides are integrals of one RK4 solution: 1e-6 relative is far above its error.
    assert (ke0 + mag0) - ke1 == pytest.approx(losses - y[layout.E_DC], rel=1e-6)
    assert y[layout.E_DC] < 0.0                     # the freewheel current charged the bus
