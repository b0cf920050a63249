# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The node graph as a whole: what ``halfev-launch``, ``halfev-bench`` and ``halfev-soak`` share.

* :mod:`~halfev_ros.graph.params`: the node and recorder parameters of one vehicle, and
  the params file of node processes;
* :mod:`~halfev_ros.graph.inputs`: the scenario and parameters recorded in a bag;
* :mod:`~halfev_ros.graph.inprocess`: every node in one process on one executor;
* :mod:`~halfev_ros.graph.processes`: one process per node, started the way ``ros2 run``
  starts it, and the one way to stop them.
"""
