# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""CDR encoding of the contract's messages without ROS: fixed layouts, series, single messages.

* :mod:`~halfev_ros.io.cdr.layout`: the wire format (encapsulation, alignment) and the
  parts of a message that never change (:class:`MultiArrayLayout`, :class:`FixedLayout`,
  :func:`joint_state_layout`, :func:`battery_state_layout`, :func:`odometry_layout`);
* :mod:`~halfev_ros.io.cdr.series`: a whole series of messages at once (numpy), for the
  offline bags;
* :mod:`~halfev_ros.io.cdr.message`: one message of a standard type, encoders and fast
  decoders;
* :mod:`~halfev_ros.io.cdr.topics`: the graph's hot topics by name (``hall_bytes``,
  ``gates_from_bytes``, ...), what the nodes use per tick.

This package re-exports the names of the first three, so ``cdr.float64(...)`` and
``cdr.clock_bytes(t)`` keep working; the per-topic names are imported from
:mod:`~halfev_ros.io.cdr.topics`.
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
