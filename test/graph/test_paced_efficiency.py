# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""A paced run's efficiencies come from integrated energies per segment and stay within 1.

A sample-by-sample quotient of instantaneous powers gave 0.371 for a paced run (issue 21
item 4). Here a paced in-process graph (what ``halfev-launch --mode paced`` runs) drives
then brakes; its bag summary (what the launch prints) gives each segment's traction or
regeneration efficiency in (0, 1], each checked against energy conservation: DC minus
mechanical energy of the segment is the copper loss, integrated independently from the
recorded phase currents.
"""

import numpy as np
import pytest

from halfev_ros.config.params import load_config
from halfev_ros.config.scenario import Scenario
from halfev_ros.graph.inprocess import InProcessGraph
from halfev_ros.graph.params import node_parameters, recorder_parameters
from halfev_ros.graph.summary import bag_summary
from halfev_ros.io import bag
from halfev_ros.sim.summary import J_PER_WH

pytestmark = pytest.mark.graph

NS = "/pe"
RATE = 0.05   # sim s per wall s
SCENARIO = """
scenario:
  name: paced_drive_and_brake
  description: a short drive and brake, paced
  vehicle: half_ev
  initial:
    speed_kmh: 60.0
  wind_kmh: 0.0
  road: dry
  segments:
    - {name: accelerate, duration: 0.6, ramp_kmh: [60.0, 62.0], ramp_time: 0.5}
    - {name: decelerate, duration: 0.6, ramp_kmh: [62.0, 58.0], ramp_time: 0.5}
"""


def test_paced_run_efficiencies_are_integrated_energies_within_one(tmp_path):
    path = tmp_path / "drive.yaml"
    path.write_text(SCENARIO)
    out = str(tmp_path / "bag")
    sc = Scenario.load(str(path))
    cfg = load_config(sc.vehicle)
    params = node_parameters(cfg, sc, mode="paced", rate=RATE, record=True)
    # on a loaded machine ticks may run fail-safe (open bridge): allowed here, the energy
    # balance holds on every tick
    params["plant"]["failsafe_error_share"] = 1.0
    graph = InProcessGraph([(NS, params)], [(NS, recorder_parameters(cfg, sc, out,
                                                                       mode="paced",
                                                                       rate=RATE))])
    try:
        failed = graph.spin(wall_limit=600)
        assert not failed, [n.failure for n in failed]
    finally:
        graph.shutdown()
    s = bag_summary(out, NS, cfg, sc, 1.0)
    kinds = {}
    currents = bag.read_arrays(out, f"{NS}/phase_currents")
    t_i = currents.time_ns * 1e-9
    dt_i = 1.0 / cfg["current_pi"]["current_loop_rate"]
    resistance = cfg["plant"]["phase_resistance"]
    ends = [g["start_s"] for g in s["segments"][1:]] + [sc.duration]
    for seg, end in zip(s["segments"], ends, strict=False):
        trac, regen = seg["traction_efficiency"], seg["regeneration_efficiency"]
        eff = trac if trac is not None else regen
        assert eff is not None and 0.0 < eff <= 1.0, seg
        kinds[seg["name"]] = "traction" if trac is not None else "regeneration"
        # conservation: E_dc = E_mech + copper loss, the loss from the phase currents
        m = (t_i > seg["start_s"]) & (t_i <= end)
        copper = resistance * float(np.sum(currents.data[m] ** 2)) * dt_i
        dc = seg["energy_net_Wh"] * J_PER_WH
        mech = dc * trac if trac is not None else dc / regen
        assert dc - mech == pytest.approx(copper, rel=0.05), (seg, copper)
    assert kinds == {"accelerate": "traction", "decelerate": "regeneration"}
    for key in ("traction_efficiency", "regeneration_efficiency"):
        assert 0.0 < s[key] <= 1.0, (key, s[key])
