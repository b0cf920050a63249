# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Energies and efficiencies: one computation (``sim.summary.energy_figures``) for
halfev-sim, halfev-launch's bag summary and the report, from integrated energies per
segment.

Every shipped scenario (its first WINDOW s) must give efficiencies in (0, 1] and the
plant's own DC-energy integral; the bag of a run holds the end-of-run plant_state row, so
the figures of the bag (report, bag summary) are halfev-sim's exactly.
"""

import math

import numpy as np
import pytest

from halfev_ros.config.params import load_config
from halfev_ros.config.scenario import Scenario
from halfev_ros.graph.summary import bag_summary
from halfev_ros.io import bag
from halfev_ros.resources import config_dir, known_names
from halfev_ros.sim import runner
from halfev_ros.sim.bag import write_bag
from halfev_ros.sim.summary import J_PER_WH, summary
from halfev_ros.tools.report.log import open_log
from halfev_ros.tools.report.summary import summarize

WINDOW = 40.0   # s of each scenario (udds idles for its first 20 s)
SCENARIOS = known_names(config_dir("scenarios"), ".yaml")
FIGURES = ("energy_drawn_Wh", "energy_regenerated_Wh", "energy_net_Wh", "traction_efficiency",
           "regeneration_efficiency")


@pytest.fixture(scope="module", params=SCENARIOS)
def run(request, tmp_path_factory):
    sc = Scenario.load(request.param)
    res = runner.run(load_config(sc.vehicle), sc, duration=min(WINDOW, sc.duration),
                     record_current=False)
    path = str(tmp_path_factory.mktemp("bags") / request.param)
    write_bag(res, path)
    return res, path


def _efficiencies(s):
    out = [("run", k, s[k]) for k in ("traction_efficiency", "regeneration_efficiency")]
    for g in s["segments"]:
        out += [(g["name"], k, g.get(k)) for k in ("traction_efficiency",
                                                   "regeneration_efficiency")]
    return [(where, k, x) for where, k, x in out if x is not None]


def test_efficiencies_are_at_most_one_on_every_scenario(run):
    res, _ = run
    s = summary(res)
    found = _efficiencies(s)
    assert found, "no motoring or regenerating segment"
    for where, kind, x in found:
        assert 0.0 < x <= 1.0, (res.scenario.name, where, kind, x)


def test_net_energy_is_the_plants_integral(run):
    """The rows' period means times the period sum to the plant's DC-energy integral, the
    last speed-loop period (the end-of-run row) included."""
    res, _ = run
    s = summary(res)
    assert s["energy_net_Wh"] == pytest.approx(res.energy["dc"] / J_PER_WH, rel=1e-9,
                                               abs=1e-9)
    assert s["energy_drawn_Wh"] - s["energy_regenerated_Wh"] == pytest.approx(
        s["energy_net_Wh"], rel=1e-9, abs=1e-9)


def test_report_and_bag_summary_give_halfev_sims_figures(run):
    """Bit-identical data, the same figures: the report of the run's bag and halfev-launch's
    bag summary against halfev-sim's summary (main: 26.95 vs 26.80 Wh drawn on the
    three-wheeler, the last tick missing from the bag)."""
    res, path = run
    sim_s = summary(res)
    state = bag.read_arrays(path, "/plant_state")
    assert len(state.time_ns) == len(res.t) + 1   # the end of the run's row
    np.testing.assert_array_equal(state.data[-1], res.final_state)
    assert state.time_ns[-1] == round(res.duration * 1e9)
    rep = summarize(open_log(path))
    launch = bag_summary(path, "/", res.config, res.scenario, 1.0)
    for other in (rep, launch):
        for key in FIGURES:
            a, b = sim_s[key], other[key]
            if a is None or b is None:
                assert a is b, key
            else:
                assert math.isclose(a, b, rel_tol=1e-12, abs_tol=1e-12), (key, a, b)
        by_name = {(g["name"], g["start_s"]): g for g in other["segments"]}
        for g in sim_s["segments"]:
            o = by_name[(g["name"], g["start_s"])]
            for key in ("energy_net_Wh", "traction_efficiency", "regeneration_efficiency"):
                assert (g[key] is None and o[key] is None) or math.isclose(
                    g[key], o[key], rel_tol=1e-12, abs_tol=1e-12), (g["name"], key)


def test_efficiency_is_the_energy_quotient_of_an_independent_integration():
    """short_test's segments: traction efficiency = mechanical over DC energy of the
    segment: 1 minus it is the copper loss over the DC energy, the loss integrated here from
    the recorded phase currents (sum Rs*i^2 per current-loop tick)."""
    sc = Scenario.load("short_test")
    res = runner.run(load_config(sc.vehicle), sc)
    s = summary(res)
    plant = res.config["plant"]
    ends = [g["start_s"] for g in s["segments"][1:]] + [res.duration]
    for seg, end in zip(s["segments"], ends, strict=False):
        assert seg["traction_efficiency"] is not None, seg["name"]
        # DC = mechanical + copper (+ magnetic): the quotient is below 1 by the copper share
        m = (res.current_t >= seg["start_s"]) & (res.current_t < end)
        copper = float(np.sum(plant["phase_resistance"] * np.sum(res.currents[m] ** 2,
                                                                 axis=1))) * (
            res.current_t[1] - res.current_t[0])
        dc = seg["energy_net_Wh"] * J_PER_WH
        assert 1.0 - seg["traction_efficiency"] == pytest.approx(copper / dc, rel=0.02), seg
    assert 0.85 < s["traction_efficiency"] < 1.0
