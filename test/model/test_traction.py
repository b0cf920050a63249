# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Traction control: a slip PI limiting the current reference on a slippery road.

The tire's peak slip comes from the tire model on its own (``tire.peak``); the runs are
the offline runner's, and the lockstep graph with the traction node must equal it.
"""

import numpy as np
import pytest
import yaml

from halfev_ros.config.params import load_config
from halfev_ros.config.scenario import Scenario
from halfev_ros.io import bag
from halfev_ros.model.control.traction import TractionControl
from halfev_ros.model.plant import layout as L
from halfev_ros.model.plant.tire import peak
from halfev_ros.sim import runner

TARGET = 0.01   # below the ice's peak slip (0.011 at the front load)
BAND = 0.004    # |slip - target| once the launch transient is over (0.5 s)


def _ice_launch(duration=3.0, folder=None):
    """launch_limit's ice launch alone; written to ``folder`` when the graph needs a file."""
    data = {"scenario": {
        "name": "ice_launch", "vehicle": "half_ev", "initial": {"speed_kmh": 0.0},
        "road": "ice", "segments": [{"name": "launch ice", "duration": duration,
                                     "ramp_kmh": [0.0, 40.0], "ramp_time": 0.1}]}}
    if folder is None:
        return Scenario(data)
    path = folder / "ice_launch.yaml"
    path.write_text(yaml.safe_dump(data), encoding="utf-8")
    return Scenario.load(str(path))


def _config(enabled):
    return load_config("half_ev", {"traction": {"enabled": enabled, "target_slip": TARGET}})


@pytest.fixture(scope="module")
def ice_runs():
    sc = _ice_launch()
    return (runner.run(_config(False), sc, record_current=False),
            runner.run(_config(True), sc, record_current=False))


def test_on_ice_the_slip_passes_the_peak_without_and_holds_the_target_with(ice_runs):
    off, on = ice_runs
    fz = float(off.column("normal_load_front").mean())
    _, peak_slip = peak(off.config["plant"]["tire_model"], "ice", fz)
    assert abs(off.column("slip")).max() > 5 * peak_slip      # the wheel spins up
    assert peak_slip > TARGET
    late = on.t >= 0.5
    assert np.abs(on.column("slip")[late] - TARGET).max() < BAND
    # the limited reference is what current_pi got; the speed PI asked for more
    assert (on.traction_ref[late] < on.current_ref[late] - 1.0).all()
    v_off, v_on = off.column("vehicle_speed")[-1], on.column("vehicle_speed")[-1]
    assert v_on > 1.5 * v_off


def test_energy_balances_under_traction_control(ice_runs):
    run = ice_runs[1]
    plant = run.config["plant"]
    m, j, lc = plant["mass"], plant["wheel_inertia"], plant["phase_inductance"]

    def stored(y):   # kinetic (vehicle, wheel) and magnetic energy [J] (docs/model.md sec. 9)
        return (0.5 * m * y[L.Y_V] ** 2 + 0.5 * j * y[L.Y_W] ** 2
                + 0.5 * lc * float(np.sum(y[L.Y_IA:L.Y_IA + L.N_PHASES] ** 2)))

    e = run.energy
    losses = ("copper", "viscous", "aero", "rolling_front", "rolling_rear", "tire_slip",
              "potential")
    accounted = stored(run.y_final) - stored(run.meta["y0"]) + sum(e[k] for k in losses)
    assert e["dc"] == pytest.approx(accounted, rel=1e-5, abs=1e-5 * e["drawn"])


def test_off_is_the_plain_cascade_bit_for_bit():
    sc = _ice_launch(0.3)
    plain = runner.run(load_config("half_ev"), sc)
    off = runner.run(_config(False), sc)
    assert off.traction_ref is None
    assert np.array_equal(plain.duty, off.duty) and np.array_equal(plain.state, off.state)


def test_limiter_passes_small_slip_and_limits_both_directions():
    params = dict(load_config("half_ev")["traction"], target_slip=0.05, kp=100.0, ki=0.0)
    tc = TractionControl(params, 1e-3, 0.3)
    assert tc.update(80.0, 10.0 / 0.3, 10.0) == 80.0            # no slip: unchanged
    assert tc.update(-80.0, 10.0 / 0.3, 10.0) == -80.0
    spin = tc.update(120.0, 13.0 / 0.3, 10.0)                   # slip 0.23 > 0.05
    lock = tc.update(-120.0, 10.0 * (1.0 - 3.0 / 13.0) / 0.3, 10.0)   # slip -0.23
    expected = params["current_limit"] + 100.0 * (0.05 - 0.3 / 1.3)
    assert spin == pytest.approx(expected) and lock == pytest.approx(-expected)


@pytest.mark.graph
def test_graph_with_traction_equals_offline(tmp_path, rclpy_context):
    from halfev_ros.graph.inprocess import InProcessGraph
    from halfev_ros.graph.params import node_parameters, recorder_parameters
    sc = _ice_launch(0.4, tmp_path)
    # the default target: estimated from plant_state, which the traction node then reads;
    # speed_pi integrates against traction_ref
    cfg = load_config("half_ev", {"traction": {"enabled": True}})
    assert cfg["traction"]["target_slip"] == 0.0
    out = str(tmp_path / "bag")
    params = node_parameters(cfg, sc, record=True)
    assert "traction" in params
    graph = InProcessGraph([("/", params)], [("/", recorder_parameters(cfg, sc, out))],
                           context=rclpy_context)
    try:
        failed = graph.spin(wall_limit=240)
        assert not failed, [n.failure for n in failed]
    finally:
        graph.shutdown()
    res = runner.run(cfg, sc)
    assert (res.traction_ref < res.current_ref - 1.0).any()     # the limiter acted
    # traction_ref: the recorder takes the optional node's topic when the node runs
    for name, ref in (("current_ref", res.current_ref), ("traction_ref", res.traction_ref),
                      ("duty", res.duty), ("plant_state", res.published_state),
                      ("phase_currents", res.currents)):
        got = bag.read_arrays(out, "/" + name).data
        assert got.shape == ref.shape and np.array_equal(got, ref), name
    # the report reads it at the plant_state times, and its traction figure draws it
    from matplotlib.figure import Figure

    from halfev_ros.tools.report.log import open_log
    from halfev_ros.tools.report.traction import draw_traction
    log = open_log(out)
    # the end of the run's plant_state row takes the last tick's reference
    assert np.array_equal(log.traction_ref[:-1], res.traction_ref)
    assert log.traction_ref[-1] == res.traction_ref[-1]
    fig = Figure()
    assert draw_traction(fig, log)
    assert len(fig.axes) == 3
