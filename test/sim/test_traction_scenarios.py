# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Traction at the limit: scenarios launch_limit and brake_limit (config/scenarios) on their
car half_ev_peak (the reference car at its in-wheel motor's 600 A peak current).

Each scenario has one full-current segment per road (dry, wet, snow, ice). The road's peak
slip and peak force are found here by a dense scan of the Pacejka '89 curve at the
segment's front load (not from the package's peak search). Without traction control the
slip passes the peak on every road; with it at its defaults (each road's segment run
alone; the target is estimated at 0.8 of the road's peak slip from the measured slip,
force and load) the slip stays within 30 % of 0.8 of the scanned peak slip and the car
gains or sheds more speed in the first second; after the cut speed_pi reaches its
reference without passing it by more than 0.3 km/h. The energy of the strongly slipping
runs must still balance (docs/model.md sec. 9).
"""

import numpy as np
import pytest

from halfev_ros.config.params import load_config
from halfev_ros.config.scenario import Scenario
from halfev_ros.model.plant import layout as L
from halfev_ros.model.plant.tire import TIRE_MODELS, tire_coefficients, tire_force
from halfev_ros.sim import runner

ROADS = ("dry", "wet", "snow", "ice")
MODEL = "pacejka89"
# half_ev.yaml: mass, wheel inertia, phase inductance, wheel radius, Kt (= Ke per phase)
M, J, LC, R, KT = 600.0, 1.5, 0.0003, 0.28, 1.3
TARGET_SHARE = 0.8   # traction control's target slip, share of the road's peak slip
BAND = 0.3           # |slip - target| / target, from SETTLE s on while the limiter cuts
SETTLE = 0.5         # s after the step of the reference
WINDOW = 2.0         # s, one road's segment run alone


def peak_of(road, fz):
    """(slip ratio, force [N]) of the largest tire force on ``road`` at load ``fz`` [N]
    (dense scan)."""
    grid = np.linspace(1e-4, 1.0, 20000)
    coeffs = tire_coefficients(MODEL, road)
    force = np.array([tire_force(TIRE_MODELS[MODEL], s, fz, coeffs) for s in grid])
    k = int(np.argmax(force))
    return float(grid[k]), float(force[k])


def peak_slip(road, fz):
    return peak_of(road, fz)[0]


def run_scenario(name, traction=False):
    sc = Scenario.load(name)
    cfg = load_config(sc.vehicle, {"traction": {"enabled": traction}})
    return runner.run(cfg, sc, record_current=False)


@pytest.fixture(scope="module")
def launch():
    return run_scenario("launch_limit")


@pytest.fixture(scope="module")
def brake():
    return run_scenario("brake_limit")


def limit_segments(run, kind):
    """{road: (slip, front load, vehicle speed) arrays} of the ``kind`` segments."""
    out = {}
    for seg in run.scenario.segments:
        if seg.name.startswith(kind):
            m = (run.t >= seg.start) & (run.t < seg.start + seg.duration)
            out[seg.road] = (run.column("slip")[m], run.column("normal_load_front")[m],
                             run.column("vehicle_speed")[m])
    return out


def test_each_road_has_one_limit_segment(launch, brake):
    assert launch.scenario.vehicle == brake.scenario.vehicle == "half_ev_peak"
    assert sorted(limit_segments(launch, "launch")) == sorted(ROADS)
    assert sorted(limit_segments(brake, "brake")) == sorted(ROADS)


def test_peak_car_is_the_reference_car_at_a_current_above_every_roads_need(launch, brake):
    """half_ev_peak differs from half_ev only in the current limits and the slip PI's
    gains; its limit exceeds the pair current ``Fx_peak*r/(2*Kt)`` of the tire's peak
    force at the largest front load of every limit segment, which 120 A does not on dry
    and wet."""
    peak_car, ref_car = load_config("half_ev_peak"), load_config("half_ev")
    changed = {(node, key) for node in ref_car.nodes for key in ref_car[node]
               if ref_car[node][key] != peak_car[node][key]}
    assert changed == {("speed_pi", "current_limit"), ("traction", "current_limit"),
                       ("traction", "kp"), ("traction", "ki")}
    limit = peak_car["speed_pi"]["current_limit"]
    assert peak_car["traction"]["current_limit"] == limit
    for run, kind in ((launch, "launch"), (brake, "brake")):
        for road, (_, fz, _) in limit_segments(run, kind).items():
            need = peak_of(road, float(fz.max()))[1] * R / (2.0 * KT)
            assert need < 0.9 * limit, (kind, road, need)
            if road in ("dry", "wet"):
                assert need > 2.0 * ref_car["speed_pi"]["current_limit"], (kind, road, need)


@pytest.mark.parametrize("kind", ["launch", "brake"])
def test_tire_saturates_on_every_road_without_traction_control(launch, brake, kind):
    run = launch if kind == "launch" else brake
    sign = 1.0 if kind == "launch" else -1.0
    for road, (slip, fz, _) in limit_segments(run, kind).items():
        peak = peak_slip(road, float(np.median(fz)))
        past = sign * slip > peak
        # the slip passes the peak and stays past it (the wheel spins up or locks)
        assert past.mean() > 0.85, (kind, road, past.mean())
        assert (sign * slip).max() > 3 * peak, (kind, road)


def test_the_road_limits_the_acceleration(launch):
    """Launch: the speed gained in the segment follows the road's grip order."""
    gained = {road: v[-1] - v[0] for road, (_, _, v) in limit_segments(launch, "launch").items()}
    assert gained["dry"] > gained["wet"] > gained["snow"] > gained["ice"] > 0.0


def _road_run(name, kind, road, target=None):
    """The ``kind`` segment of scenario ``name`` on ``road`` alone (WINDOW s from its start
    speed), with traction control at ``target`` (None: off)."""
    sc = Scenario.load(name)
    seg = next(s for s in sc.segments if s.name.startswith(kind) and s.road == road)
    v0, v1 = seg.v0 * 3.6, seg.v1 * 3.6
    alone = Scenario({"scenario": {
        "name": f"{kind} {road}", "vehicle": sc.vehicle, "initial": {"speed_kmh": v0},
        "road": road, "segments": [{"name": seg.name, "duration": WINDOW, "road": road,
                                    "ramp_kmh": [v0, v1], "ramp_time": seg.ramp_time}]}})
    traction = ({"enabled": False} if target is None
                else {"enabled": True} if target == "default"
                else {"enabled": True, "target_slip": target})
    return runner.run(load_config(sc.vehicle, {"traction": traction}), alone,
                      record_current=False)


@pytest.mark.parametrize("name, kind", [("launch_limit", "launch"), ("brake_limit", "brake")])
@pytest.mark.parametrize("road", ROADS)
def test_traction_control_holds_the_slip_near_the_target_and_gains_speed(name, kind, road):
    sign = 1.0 if kind == "launch" else -1.0
    off = _road_run(name, kind, road)
    peak = peak_slip(road, float(np.median(off.column("normal_load_front"))))
    target = TARGET_SHARE * peak
    on = _road_run(name, kind, road, "default")   # the estimated target
    slip = sign * on.column("slip")
    cut = np.abs(on.traction_ref) < np.abs(on.current_ref) - 1e-9   # the limiter acts
    late = cut & (on.t >= SETTLE)
    assert late.sum() > 0.4 * (on.t >= SETTLE).sum(), (kind, road)
    assert np.abs(slip[late] - target).max() < BAND * target, (kind, road)
    assert (sign * off.column("slip") > peak).mean() > 0.85, (kind, road)   # without it
    k = int(np.searchsorted(on.t, 1.0))
    v_on, v_off = on.column("vehicle_speed"), off.column("vehicle_speed")
    gain_on, gain_off = sign * (v_on[k] - v_on[0]), sign * (v_off[k] - v_off[0])
    assert gain_on > 1.2 * gain_off > 0.0, (kind, road, gain_on, gain_off)


def test_the_estimated_target_is_the_share_of_every_roads_peak_slip():
    """The default target (target_slip 0) from one measured point before the peak and two
    past it, on every road and in both directions, against the dense scan."""
    from halfev_ros.model.control.traction import target_slip
    cfg = load_config("half_ev_peak", {"traction": {"enabled": True}})
    tc = runner._Loop(cfg, Scenario.load("launch_limit")).traction
    coeffs = {road: tire_coefficients(MODEL, road) for road in ROADS}
    for road in ROADS:
        for fz in (2500.0, 3300.0, 4400.0):
            peak = peak_slip(road, fz)
            for s in (0.6 * peak, 1.5 * peak, 5.0 * peak):
                f = tire_force(TIRE_MODELS[MODEL], s, fz, coeffs[road])
                for sign in (1.0, -1.0):   # traction and braking
                    got = target_slip(tc.tp, sign, sign * s, sign * f, fz)
                    assert got == pytest.approx(TARGET_SHARE * peak, rel=2e-3), (road, fz, s)
    # a force beyond the dry curve's, or none in the demand's direction: the estimate says dry
    dry_peak = peak_slip("dry", 3300.0)
    above = 1.1 * tire_force(TIRE_MODELS[MODEL], 0.01, 3300.0, coeffs["dry"])
    for s, f in ((0.01, above), (-0.01, -above), (0.0, 0.0)):
        assert target_slip(tc.tp, 1.0, s, f, 3300.0) == pytest.approx(
            TARGET_SHARE * dry_peak, rel=2e-3)


@pytest.fixture(scope="module")
def brake_on():
    return run_scenario("brake_limit", traction=True)


def test_speed_pi_does_not_wind_up_behind_traction_control(brake_on):
    """brake_limit with traction control at its defaults: where a braking reaches 20 km/h
    (dry, wet) it stays within 0.3 km/h of it, and every recovery ramp to 60 km/h passes it
    by at most 0.3 km/h (main: 3.67 km/h below 20 on dry, 2.83 km/h above 60)."""
    v = brake_on.column("vehicle_speed") * 3.6
    reached = 0
    for seg in brake_on.scenario.segments:
        m = (brake_on.t >= seg.start) & (brake_on.t < seg.start + seg.duration)
        if seg.name.startswith("brake"):
            if v[m][-1] < 20.5:
                reached += 1
                assert v[m].min() > 20.0 - 0.3, (seg.name, v[m].min())
        else:
            assert v[m].max() < 60.0 + 0.3, (seg.name, v[m].max())
    assert reached == 2   # dry and wet; snow and ice take longer than the segment
    cut = np.abs(brake_on.traction_ref) < np.abs(brake_on.current_ref) - 1.0
    assert cut.mean() > 0.05   # the limiter acted


@pytest.mark.parametrize("name, traction", [("launch_limit", False), ("brake_limit", False),
                                             ("launch_limit", True)])
def test_energy_balances_at_the_limit(launch, brake, name, traction):
    """Also with traction control on (the limit scenarios' other path)."""
    if traction:
        run = run_scenario(name, traction=True)
    else:
        run = launch if name == "launch_limit" else brake
    y0, y1, e = run.meta["y0"], run.y_final, run.energy

    def stored(y):
        return (0.5 * M * y[L.Y_V] ** 2 + 0.5 * J * y[L.Y_W] ** 2
                + 0.5 * LC * float(np.sum(y[L.Y_IA:L.Y_IA + L.N_PHASES] ** 2)))

    losses = ("copper", "viscous", "aero", "rolling_front", "rolling_rear", "tire_slip",
              "potential")
    accounted = stored(y1) - stored(y0) + sum(e[k] for k in losses)
    # tire slip, the loss these runs are about, is far above the tolerance (1e-5 of drawn)
    assert e["tire_slip"] > 1e-3 * e["drawn"]
    assert e["dc"] == pytest.approx(accounted, rel=1e-5, abs=1e-5 * e["drawn"])


def test_report_traction_figure_finds_the_roads(launch, tmp_path):
    """tools/report/traction.py on the launch run: the road of each sample (from
    road_peak_mu) is its segment's road, each road's peak slip is the dense scan's, and
    the figure draws."""
    from types import SimpleNamespace

    from matplotlib.figure import Figure

    from halfev_ros.tools.report.traction import draw_traction, has_traction, traction_data

    log = SimpleNamespace(t=launch.t, layout="half_ev", plant_param=lambda name: None,
                          state={k: launch.column(k) for k in launch.labels})
    assert has_traction(log)
    data = traction_data(log)
    assert sorted(data) == sorted(ROADS)
    for seg in launch.scenario.segments:
        inside = data[seg.road]["t"]
        m = (launch.t >= seg.start) & (launch.t < seg.start + seg.duration)
        # every sample after the first of the segment (the environment is set at its tick)
        assert np.isin(launch.t[m][1:], inside).all(), seg.name
    for road, d in data.items():
        assert d["peak_slip"] == pytest.approx(peak_slip(road, d["fz"]), abs=1e-4)
    fig = Figure()
    assert draw_traction(fig, log)
    assert len(fig.axes) == 2   # no traction_ref: no limiter panel
    fig.savefig(tmp_path / "traction.png")
    assert (tmp_path / "traction.png").stat().st_size > 10000
