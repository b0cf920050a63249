# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Recorder node: writes the graph's topics to a rosbag2 MCAP bag, stamped in sim time.

Run with ``ros2 run halfev_ros recorder --ros-args -r __ns:=/ev -p output:=run1``.

Subscriptions are raw (the hot path never deserializes) and reliable with
KEEP_ALL history, the contract's lockstep rule, so the publishers wait for the
recorder instead of losing messages. In one process with the nodes
(``graph.inprocess.InProcessGraph``) the tick topics of our nodes come from
their publish calls instead (:mod:`halfev_ros.nodes.tap`): the same bag,
without the cost of a DDS reader to each writer.

Log times (the contract's topics carry no header stamp):

Details: docs/nodes.md.
"""

from halfev_ros.nodes.recorder.node import LOCKSTEP_QOS, Recorder, main  # noqa: F401
