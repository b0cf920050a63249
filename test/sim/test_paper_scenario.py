# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The paper-1 scenario (paper_2022, 72 s) run once offline, checked against the
paper's claims and against conservation laws.

The run is shared by the whole module (about 5 s). Claims of Ammari et al.
(2022) sec. 3 as read in docs/model.md sec. 4: no overshoot in acceleration,
zero steady-state speed error, slip inside a safety zone, regenerative torque
when decelerating. Conservation: the DC energy is accounted for by the stored
energies and the losses, and ia + ib + ic stays zero over ~60000 commutations.
"""

import math

import numpy as np
import pytest

from halfev_ros.config.params import load_config
from halfev_ros.config.scenario import Scenario
from halfev_ros.model.plant import kernel as K
from halfev_ros.sim import runner as sim
from halfev_ros.units import KMH_PER_MPS

M, G, J, LC, R = 600.0, 9.81, 1.5, 0.3e-3, 0.28
RHO, CX, S, MU_RR = 1.225, 0.35, 1.8, 0.012
SETTLE = 2.0   # s after the end of a ramp (or a step of the slope) before "settled"


@pytest.fixture(scope="module")
def run():
    cfg = load_config("half_ev")
    sc = Scenario.load("paper_2022")
    return sim.run(cfg, sc, record_current=True)


def segments(run, kind=None, rising=None):
    for seg in run.scenario.segments:
        if kind is not None and seg.kind != kind:
            continue
        if rising is not None and (seg.v1 > seg.v0) != rising:
            continue
        yield seg


def window(run, start, end):
    return (run.t >= start) & (run.t < end)


def test_scenario_is_the_paper_timeline(run):
    assert run.duration == pytest.approx(72.0)
    kinds = [(s.kind, s.road, round(s.v0 * KMH_PER_MPS), round(s.v1 * KMH_PER_MPS))
             for s in run.scenario.segments]
    assert kinds == [("ramp", "dry", 60, 80), ("ramp", "dry", 80, 60), ("ramp", "wet", 60, 80),
                     ("ramp", "wet", 80, 60), ("ramp", "wet", 60, 80), ("hold", "wet", 80, 80)]


def test_no_overshoot_in_the_accelerations(run):
    v = run.column("vehicle_speed")
    for seg in segments(run, "ramp", rising=True):
        m = window(run, seg.start, seg.start + seg.duration)
        overshoot_kmh = (v[m].max() - seg.v1) * KMH_PER_MPS
        assert overshoot_kmh < 0.5, (f"{seg.name}: {overshoot_kmh:.3f} km/h above "
                                     f"{seg.v1 * KMH_PER_MPS:.0f} km/h")
        assert v[m].max() > seg.v1 - 0.5 / KMH_PER_MPS, f"{seg.name}: never reached the target"


def test_speed_error_after_settling(run):
    # The loop controls the vehicle speed (feedback: vehicle, docs/model.md sec. 5): zero
    # steady-state error is paper 1's claim; the driven wheel leads by the traction slip.
    vw = run.column("wheel_speed") * R
    v = run.column("vehicle_speed")
    for seg in run.scenario.segments:
        settled = seg.start + (seg.ramp_time if seg.kind == "ramp" else 0.0) + SETTLE
        m = window(run, settled, seg.start + seg.duration)
        assert m.sum() >= 1000, f"{seg.name}: settled window too short"
        err_kmh = np.abs(v[m] - run.speed_ref[m]) * KMH_PER_MPS
        assert err_kmh.max() < 0.05, f"{seg.name}: vehicle speed error {err_kmh.max():.3f} km/h"
        lead_kmh = (vw[m] - v[m]) * KMH_PER_MPS
        assert lead_kmh.min() > 0.0 and lead_kmh.max() < 1.0, f"{seg.name}: wheel lead"


def mf89_force(slip, fz, ratio):
    """The '89 formula of docs/model.md (dry set, b1 and b2 scaled by the road ratio),
    vectorised in slip."""
    b0, b1, b2, b3, b4, b5, b6, b7, b8 = (1.65, -21.3, 1144.0, 49.6, 226.0, 0.069, -0.006, 0.056,
                                          0.486)
    f = fz / 1000.0
    d = ratio * (b1 * f + b2) * f
    bb = (b3 * f * f + b4 * f) * math.exp(-b5 * f) / (b0 * d)
    e = b6 * f * f + b7 * f + b8
    x = bb * 100.0 * slip
    return d * np.sin(b0 * np.arctan(x - e * (x - np.arctan(x))))


def peak_slip_89(fz, ratio):
    grid = np.linspace(1e-4, 0.5, 50000)   # 1e-5 resolution, far finer than the margin
    return grid[np.argmax(mf89_force(grid, fz, ratio))]


def test_slip_stays_below_the_peak_slip(run):
    slip = run.column("slip")
    fz = run.column("normal_load_front")
    for road, ratio in (("dry", 1.0), ("wet", 0.82)):
        m = np.array([run.scenario.environment(t)[0] == road for t in run.t])
        # The peak slip depends on the load; take the smallest over the loads seen on this road.
        peak = min(peak_slip_89(f, ratio) for f in np.linspace(fz[m].min(), fz[m].max(), 5))
        assert 0.05 < peak < 0.15
        assert np.abs(slip[m]).max() < peak, (f"{road}: slip {np.abs(slip[m]).max():.4f} >= "
                                              f"peak {peak:.4f}")


def test_regenerative_torque_while_decelerating(run):
    te = run.column("motor_torque")
    p_dc = run.column("dc_power")
    for seg in segments(run, "ramp", rising=False):
        # Past the first second of the ramp the speed loop has taken up the new slope.
        m = window(run, seg.start + 1.0, seg.start + seg.ramp_time)
        assert te[m].max() < 0.0, f"{seg.name}: motor torque not negative throughout the ramp"
        assert p_dc[m].mean() < 0.0, f"{seg.name}: no power returned to the bus"
    assert run.energy["regenerated"] > 0.0


def test_controller_limits_and_torque_sign_in_the_accelerations(run):
    assert np.abs(run.current_ref).max() <= 120.0          # speed-PI output limit
    assert np.abs(run.duty).max() <= 1.0
    # Accelerations need positive torque throughout the ramp.
    te = run.column("motor_torque")
    for seg in segments(run, "ramp", rising=True):
        assert te[window(run, seg.start + 1.0, seg.start + seg.ramp_time)].min() > 0.0


def test_current_sum_stays_zero_over_many_commutations(run):
    commutations = np.count_nonzero(np.diff(run.hall))
    assert commutations > 50000
    assert np.abs(run.currents.sum(axis=1)).max() < 1e-9
    assert abs(run.y_final[0:3].sum()) < 1e-9


def test_energy_balance_over_the_scenario(run):
    _check_energy_balance(run)


def test_energy_balance_with_overlapping_commutation():
    """The overlap law (commutation.overlap) changes the switching, not the bookkeeping."""
    res = sim.run(load_config("half_ev", {"commutation": {"overlap": True}}),
                  Scenario.load("paper_2022"), record_current=False)
    _check_energy_balance(res)


def _check_energy_balance(run):
    y0, y1, e = run.meta["y0"], run.y_final, run.energy

    def stored(y):
        kinetic = 0.5 * M * y[K.Y_V] ** 2 + 0.5 * J * y[K.Y_W] ** 2
        magnetic = 0.5 * LC * float(np.sum(y[0:3] ** 2))
        return kinetic + magnetic

    losses = ("copper", "viscous", "aero", "rolling_front", "rolling_rear", "tire_slip",
              "potential")
    accounted = stored(y1) - stored(y0) + sum(e[name] for name in losses)
    # docs/model.md asks for 1 %; the terms are integrals of one RK4 solution, so they balance far
    # better (measured 1e-8). 1e-4 of the DC energy is below the smallest loss term (tire slip,
    # 0.6 %), so leaving any one term out fails.
    assert e["dc"] == pytest.approx(accounted, rel=1e-4)
    assert min(e[name] for name in losses) > 1e-3 * e["dc"]
    assert e["dc"] == pytest.approx(e["drawn"] - e["regenerated"], rel=1e-12)


def test_energy_integrals_match_the_sampled_forces(run):
    """Aero, rear rolling and potential energy from the 1 kHz samples (rectangle rule)."""
    dt = run.t[1] - run.t[0]
    v = run.column("vehicle_speed")
    slope = run.column("slope")
    # Drag from the speed by hand, not from the plant output
    vr = v + run.column("wind_speed")
    drag = 0.5 * RHO * CX * S * vr * np.abs(vr)
    # Rectangle rule on a smooth signal at 1 kHz over 72 s: relative error ~1e-5; 1e-3 also
    # absorbs the ripple of the rolling force with the load.
    assert np.sum(drag * v) * dt == pytest.approx(run.energy["aero"], rel=1e-3)
    assert np.sum(MU_RR * run.column("normal_load_rear") * v) * dt == pytest.approx(
        run.energy["rolling_rear"], rel=1e-3)
    # Potential energy = M g sin(slope) * distance on the slope
    on_slope = slope > 0
    x = run.column("position")
    distance = x[on_slope][-1] + v[on_slope][-1] * dt - x[on_slope][0]
    assert run.energy["potential"] == pytest.approx(
        M * G * math.sin(math.radians(3.0)) * distance, rel=1e-3)
