# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""CDR encoding of the contract's messages without ROS: fixed layouts, series, single messages.

:mod:`~halfev_ros.io.cdr.layout` (wire format, fixed layouts), :mod:`~halfev_ros.io.cdr.series`
(a series at once, numpy), :mod:`~halfev_ros.io.cdr.message` (one message) are re-exported
here (``cdr.float64(...)``, ``cdr.clock_bytes(t)``); the graph's hot topics by name are in
:mod:`~halfev_ros.io.cdr.topics`. Encoders give rclpy's bytes with zero padding.
Details: docs/topics.md, "Raw CDR on the hot path".
"""

from halfev_ros.io.cdr.layout import (  # noqa: F401
                                      EMPTY_LAYOUT,
                                      ENCAPSULATION,
                                      FixedLayout,
                                      MultiArrayLayout,
                                      battery_current,
                                      battery_state_layout,
                                      header_fields,
                                      joint_state_layout,
                                      odometry_layout,
                                      power_supply_status,
)
from halfev_ros.io.cdr.message import (  # noqa: F401
                                      clock_bytes,
                                      clock_time_ns,
                                      float64_bytes,
                                      float64_multiarray_bytes,
                                      serialize,
                                      uint8_multiarray_bytes,
)
from halfev_ros.io.cdr.series import clock, float64, float64_multiarray, uint8_multiarray  # noqa: F401
