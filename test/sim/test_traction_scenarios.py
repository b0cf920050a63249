# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Traction at the limit: scenarios launch_limit and brake_limit (config/scenarios), without
traction control, at the drive's default current limit (120 A).

Each scenario has one full-current segment per road (dry, wet, snow, ice). The road's peak
slip is found here by a dense scan of the Pacejka '89 curve at the segment's front load
(not from the package's peak search), and the energy of the strongly slipping runs must
still balance (docs/model.md sec. 9).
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
# half_ev.yaml: mass, wheel inertia, phase inductance
M, J, LC = 600.0, 1.5, 0.0003


def peak_slip(road, fz):
    """Slip ratio of the largest tire force on ``road`` at load ``fz`` [N] (dense scan)."""
    grid = np.linspace(1e-4, 1.0, 20000)
    coeffs = tire_coefficients(MODEL, road)
    force = [tire_force(TIRE_MODELS[MODEL], s, fz, coeffs) for s in grid]
    return float(grid[int(np.argmax(force))])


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
    assert sorted(limit_segments(launch, "launch")) == sorted(ROADS)
    assert sorted(limit_segments(brake, "brake")) == sorted(ROADS)


@pytest.mark.parametrize("kind", ["launch", "brake"])
def test_tire_saturates_on_snow_and_ice_not_on_dry_and_wet(launch, brake, kind):
    run = launch if kind == "launch" else brake
    sign = 1.0 if kind == "launch" else -1.0
    for road, (slip, fz, _) in limit_segments(run, kind).items():
        peak = peak_slip(road, float(np.median(fz)))
        past = sign * slip > peak
        if road in ("snow", "ice"):
            # the slip passes the peak and stays past it (the wheel spins up or locks)
            assert past.mean() > 0.9, (kind, road, past.mean())
            assert (sign * slip).max() > 3 * peak, (kind, road)
        else:
            # 120 A at the wheel is well inside what dry and wet carry
            assert not past.any(), (kind, road)
            assert np.abs(slip).max() < 0.5 * peak, (kind, road)


def test_the_road_limits_the_acceleration(launch):
    """Launch: the speed gained in the segment follows the road's grip order."""
    gained = {road: v[-1] - v[0] for road, (_, _, v) in limit_segments(launch, "launch").items()}
    assert gained["dry"] == pytest.approx(gained["wet"], rel=1e-2)   # both below the peak
    assert gained["wet"] > gained["snow"] > gained["ice"] > 0.0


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
    fig.savefig(tmp_path / "traction.png")
    assert (tmp_path / "traction.png").stat().st_size > 10000
