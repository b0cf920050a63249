# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Plant node: inverter + BLDC in-wheel motor + tire + chassis; owns the sim time.

Publishes the sensors (``hall``, ``phase_currents`` every current-loop tick;
``wheel_speed``, ``vehicle_speed``, ``wheel_state``, ``dc_bus``, ``odom``,
``plant_state`` and ``/clock`` every speed-loop tick) and integrates one
current-loop tick under the six switch commands of ``gates``.

Details: docs/nodes.md.
"""

from halfev_ros.nodes.plant.node import PLANT_NODE_PARAMS, PlantNode, main  # noqa: F401
