# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The plant's run-time fault parameters (``fault_*``) as manual faults of the schedule.

Each parameter takes effect at the next speed-loop tick
(:class:`halfev_ros.config.faults.FaultSchedule`); ``ros2 param set /plant
fault_road ice`` puts the driven wheel on ice until it is set back to none.
"""

import json

from std_msgs.msg import String

from halfev_ros.config.faults import PHASES
from halfev_ros.config.params import Spec
from halfev_ros.model.plant.tire import ROADS
from halfev_ros.nodes.common import TICK_QOS

FAULT_PARAMS = {
    "fault_hall": Spec(str, "none", "", "Hall sensor fault: none, stuck (code frozen when set) or "
                       "invalid (reports 000: the commutation opens the switches)",
                       choices=("none", "stuck", "invalid")),
    "fault_current_phase": Spec(str, "a", "", "Phase of the current-sensor fault",
                                choices=tuple(PHASES)),
    "fault_current_offset": Spec(float, 0.0, "A", "Current-sensor offset added to the reported "
                                 "current", min=-1000.0, max=1000.0),
    "fault_current_gain": Spec(float, 1.0, "", "Current-sensor gain applied to the reported "
                               "current", min=0.0, max=10.0),
    "fault_dc_voltage": Spec(float, 0.0, "V", "DC bus voltage during a sag; 0 means the nominal "
                             "dc_voltage", min=0.0, max=2000.0),
    "fault_road": Spec(str, "none", "", "Road surface under the driven wheel instead of the "
                       "scenario's; none: the scenario's", choices=("none",) + tuple(ROADS)),
}


def manual_faults(values):
    """``{fault kind: settings or None}`` that the ``fault_*`` parameters in ``values`` ask for."""
    hall = values["fault_hall"]
    current = None
    if values["fault_current_offset"] != 0.0 or values["fault_current_gain"] != 1.0:
        current = {"phase": values["fault_current_phase"],
                   "offset": values["fault_current_offset"],
                   "gain": values["fault_current_gain"]}
    return {
        "hall_stuck": {} if hall == "stuck" else None,
        "hall_invalid": {"code": 0} if hall == "invalid" else None,
        "current_sensor": current,
        "dc_sag": ({"voltage": values["fault_dc_voltage"]}
                   if values["fault_dc_voltage"] > 0 else None),
        "road": {"road": values["fault_road"]} if values["fault_road"] != "none" else None,
    }


class FaultParameters:
    """Applies the ``fault_*`` parameters to ``schedule`` (only the kinds that changed) and
    announces every fault start and end on the ``faults`` topic."""

    def __init__(self, node, schedule):
        self.node = node
        self.schedule = schedule
        self.applied = {}
        self.pub = node.create_publisher(String, "faults", TICK_QOS)

    def apply(self, values):
        for kind, settings in manual_faults(values).items():
            if self.applied.get(kind) != settings:
                self.schedule.set_manual(kind, settings)
                self.applied[kind] = settings

    def announce(self, changes):
        """Publish fault starts and ends (JSON with sim time ``t`` [s], position ``x`` [m])."""
        for item in changes:
            self.pub.publish(String(data=json.dumps(item)))
            self.node.get_logger().warning(
                f"fault {item['state']}: {item['name']} ({item['kind']}) at t = "
                f"{item['t']:.4f} s, x = {item['x']:.2f} m")
