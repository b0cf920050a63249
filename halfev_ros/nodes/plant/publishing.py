# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The plant's sensor topics: one message per tick of their loop, as raw CDR bytes.

Current loop: ``hall`` and ``phase_currents``. Speed loop: ``/clock`` (if
published), ``wheel_speed``, ``vehicle_speed``, ``wheel_state`` (stamped with
the sim time), ``dc_bus`` (current negative while drawing, as BatteryState
defines it), ``odom`` (REP-105 frames behind the namespace's frame prefix) and
``plant_state`` (labelled values). Every message has a fixed layout built once
(:mod:`halfev_ros.io.cdr`) and goes out through the publisher's handle, held
back by a stalled reader (:func:`halfev_ros.nodes.backpressure.held_publish`).
"""

from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt
from nav_msgs.msg import Odometry
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import BatteryState, JointState
from std_msgs.msg import Float64, Float64MultiArray, UInt8MultiArray

from halfev_ros import contract
from halfev_ros.io.cdr.layout import (
    MultiArrayLayout,
    battery_current,
    battery_state_layout,
    joint_state_layout,
    odometry_layout,
    power_supply_status,
)
from halfev_ros.io.cdr.message import clock_bytes, float64_bytes
from halfev_ros.io.cdr.topics import hall_bytes, phase_currents_bytes
from halfev_ros.model.plant import kernel as K
from halfev_ros.nodes.backpressure import held_publish
from halfev_ros.nodes.qos import TICK_QOS

if TYPE_CHECKING:
    from halfev_ros.nodes.base import HalfevNode

SENSOR_TYPES = {
    "hall": UInt8MultiArray,
    "phase_currents": Float64MultiArray,
    "wheel_speed": Float64,
    "vehicle_speed": Float64,
    "wheel_state": JointState,
    "dc_bus": BatteryState,
    "odom": Odometry,
    "plant_state": Float64MultiArray,
}
# indices in the plant_state values (the first labels of every layout)
DC_CURRENT = contract.PLANT_STATE_LABELS.index("dc_current")
POSITION = contract.PLANT_STATE_LABELS.index("position")
VEHICLE_SPEED = contract.PLANT_STATE_LABELS.index("vehicle_speed")
CURRENTS = slice(K.Y_IA, K.Y_IC + 1)                           # ia, ib, ic [A] in the state


class SensorPublishers:
    """The publishers of the plant ``node`` for the sensors of ``plant`` (a model Plant).

    :attr:`pub` maps topic -> rclpy publisher (for match counts), :attr:`raw`
    topic -> the raw publish function; :attr:`hall` and :attr:`phase_currents`
    are the current-loop ones.
    """

    def __init__(self, node: "HalfevNode", plant: Any, publish_clock: bool = True) -> None:
        self.plant = plant
        self.pub = {name: node.create_publisher(msg_type, name, TICK_QOS)
                    for name, msg_type in SENSOR_TYPES.items()}
        if publish_clock:
            self.pub["/clock"] = node.create_publisher(Clock, "/clock", TICK_QOS)
        # a stalled reader holds the tick back instead of failing it (nodes.backpressure)
        self.raw = {name: held_publish(node, pub, name) for name, pub in self.pub.items()}
        self.hall = self.raw["hall"]
        self.phase_currents = self.raw["phase_currents"]
        self._clock = self.raw.get("/clock")
        self._joint_layout = joint_state_layout(plant.wheel_names)
        ns = node.get_namespace()
        base = contract.frame_id(ns, contract.BASE_FRAME)
        self._bus_layout = battery_state_layout(base)
        self._odom_layout = odometry_layout(contract.frame_id(ns, contract.ODOM_FRAME), base)
        labels = plant.state_labels
        if len(labels) != len(plant.aux):
            raise RuntimeError(f"plant_state: {len(labels)} labels for {len(plant.aux)} values")
        self._state_prefix = MultiArrayLayout.labelled(labels).prefix(len(labels), 8)

    def speed_loop(self, values: npt.NDArray[np.float64]) -> None:
        """The speed-loop topics of the current state; ``values``: the plant_state values."""
        p, raw = self.plant, self.raw
        t_ns = p.time_ns
        sec, nanosec = divmod(t_ns, 1_000_000_000)
        if self._clock is not None:
            self._clock(clock_bytes(t_ns))
        raw["wheel_speed"](float64_bytes(p.y[K.Y_W]))
        raw["vehicle_speed"](float64_bytes(p.y[K.Y_V]))
        pos, vel, eff = p.wheel_joint_state()
        raw["wheel_state"](self._joint_layout.encode_one(sec, nanosec, *pos, *vel, *eff))
        current = battery_current(values[DC_CURRENT])
        raw["dc_bus"](self._bus_layout.encode_one(sec, nanosec, float(p.env[K.ENV_VDC]), current,
                                                  power_supply_status(current)))
        raw["odom"](self._odom_layout.encode_one(sec, nanosec, values[POSITION],
                                                 values[VEHICLE_SPEED]))
        raw["plant_state"](self._state_prefix + values.tobytes())

    def final_state(self, values: npt.NDArray[np.float64]) -> None:
        """``plant_state`` alone at the end of the run: its last speed-loop period (dc_power,
        motor_torque_mean), which no tick row holds. No sensor topic: no controller tick."""
        self.raw["plant_state"](self._state_prefix + values.tobytes())

    def current_loop(self, code: int) -> None:
        """``hall`` (the Hall ``code`` 0..7) and ``phase_currents`` of the current state."""
        self.hall(hall_bytes(code))
        ia, ib, ic = self.plant.y[CURRENTS].tolist()
        self.phase_currents(phase_currents_bytes(ia, ib, ic))

    def faulted_current_loop(self, sensor: Any) -> None:
        """What the faulted sensors report (:class:`halfev_ros.model.faults.SensorFault`;
        the same expressions as the offline runner's)."""
        p = self.plant
        self.hall(hall_bytes(sensor.code(p.hall_code())))
        y = p.y
        ia, ib, ic = sensor.currents(y[K.Y_IA], y[K.Y_IB], y[K.Y_IC])
        self.phase_currents(phase_currents_bytes(ia, ib, ic))
