# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The plant's run-time fault parameters (``fault_*``) as manual faults of the schedule.

Each parameter takes effect at the next speed-loop tick
(:class:`halfev_ros.model.faults.FaultSchedule`); ``ros2 param set /plant
fault_road ice`` puts the driven wheel on ice until it is set back to none.
"""

from collections.abc import Iterable, Mapping
from typing import Any

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node

from halfev_ros.config.params import Spec
from halfev_ros.io import diagnostics as D
from halfev_ros.model.faults import PHASES
from halfev_ros.model.plant.roads import ROADS
from halfev_ros.nodes.qos import TICK_QOS, event_publisher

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


def manual_faults(values: Mapping[str, Any]) -> dict[str, dict[str, Any] | None]:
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

    def __init__(self, node: Node, schedule: Any) -> None:
        self.node = node
        self.schedule = schedule
        self.applied: dict[str, dict[str, Any] | None] = {}
        # every transition reaches a reader that is there (KEEP_ALL), none is overwritten
        self.pub = event_publisher(node, DiagnosticArray, "faults", TICK_QOS)

    def apply(self, values: Mapping[str, Any]) -> None:
        """Apply the ``fault_*`` values that changed to the schedule."""
        for kind, settings in manual_faults(values).items():
            if self.applied.get(kind) != settings:
                self.schedule.set_manual(kind, settings)
                self.applied[kind] = settings

    def announce(self, changes: Iterable[Any]) -> None:
        """Publish fault starts and ends: one ``DiagnosticArray`` per transition, its one
        status WARN at a start and OK at an end, the fields (sim time ``t`` [s], position
        ``x`` [m], ``state``, ``name``, ``kind``, ``source``, settings) as key-values
        (:func:`halfev_ros.io.diagnostics.fault_status`), stamped with the sim time ``t``."""
        node = self.node
        base = D.status_name(node.get_fully_qualified_name())
        hardware = D.hardware_id(node.get_namespace())
        for item in changes:
            level, suffix, message, values = D.fault_status(item)
            ns = int(round(item["t"] * 1e9))
            msg = DiagnosticArray(status=[DiagnosticStatus(
                level=bytes([level]), name=f"{base}/{suffix}", message=message,
                hardware_id=hardware, values=[KeyValue(key=k, value=v) for k, v in values])])
            msg.header.stamp = Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
            self.pub.publish(msg)
            node.get_logger().warning(message)
