# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Recorder node: writes the graph's topics to a rosbag2 MCAP bag, stamped in sim time.

Run with ``ros2 run halfev_ros recorder --ros-args -r __ns:=/ev -p output:=run1``.

Subscriptions are raw (the hot path never deserializes) and reliable with
KEEP_ALL history, the contract's lockstep rule, so the publishers wait for the
recorder instead of losing messages.

Log times (the contract's topics carry no header stamp):

* tick topics (``contract.TICK_LOOP``, matched by name under the node's
  namespace): the n-th message (n from 0) is stamped
  ``start_time + n / rate`` with ``rate`` the current or speed loop rate;
* ``/clock``: its own time (the only topic that is decoded, 8 bytes);
* any other topic: the latest ``/clock`` time received (``start_time`` before
  the first one);
* ``/parameter_events`` (recorded by default): the same, for the events of the
  nodes directly in the recorder's namespace only (one vehicle's; the others are
  counted as ``other_nodes``), so run-time parameter changes are in the log.

``/parameter_events`` and ``/diagnostics`` are taken only from this graph's own nodes
(:class:`halfev_ros.nodes.pinning.OwnNodes`): the publisher must be the node the message
speaks for (the event's ``node``, each status's ``halfev/<node>`` name) and carry a
graph node's name; anything else (a ``ros2 param``-like tool speaking for a node, a
foreign status) is not recorded, counted as ``foreign`` and named in the log. ``/clock``
and the tick topics are pinned to their producer (:class:`ProducerPins`).

The node's own timer (chunk closing, graph scans) runs on the steady clock: under
``use_sim_time`` the node clock stops when the plant does.

On SIGINT/SIGTERM, or :meth:`Recorder.close` when run in-process, the bag is
finished (summary, indexes, metadata.yaml) and received/written counts are
logged per topic.
"""

from halfev_ros.nodes.recorder.node import LOCKSTEP_QOS, Recorder, main  # noqa: F401
