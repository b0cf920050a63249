# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Figures the docs state come from runs: docs/robustness.md's ice patch of faults_demo,
read from the doc's text and compared with the offline runner's."""

import re
from pathlib import Path

import numpy as np

from halfev_ros.config.params import load_config
from halfev_ros.config.scenario import Scenario
from halfev_ros.sim import runner

DOCS = Path(__file__).resolve().parents[2] / "docs"


def test_robustness_ice_patch_figures_are_the_runs():
    text = " ".join((DOCS / "robustness.md").read_text(encoding="utf-8").split())
    found = re.search(r"ice patch 36-46 m \(([\d.]+)-([\d.]+) s, while re-accelerating\): the "
                      r"wheel spins up, peak slip ([\d.]+) at the end of the patch \(at most "
                      r"([\d.]+) on dry before it\), back below 0\.02 by ([\d.]+) s", text)
    assert found, "the ice patch sentence of docs/robustness.md changed: update this test"
    start, end, peak, before, below = (float(x) for x in found.groups())
    sc = Scenario.load("faults_demo")
    res = runner.run(load_config(sc.vehicle), sc, record_current=False)
    t, slip = res.t, np.abs(res.column("slip"))
    ice = res.column("road_peak_mu") < 0.5   # dry 1.08, ice 0.11 at this load
    assert abs(t[ice][0] - start) < 0.01 and abs(t[ice][-1] - end) < 0.01
    assert abs(slip[ice].max() - peak) < 0.0005
    assert abs(slip[(t > 1.9) & (t < t[ice][0])].max() - before) < 0.0005
    back = t[(t > t[ice][-1]) & (slip < 0.02)][0]
    assert abs(back - below) < 0.005
