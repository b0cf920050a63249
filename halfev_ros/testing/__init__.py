# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Integration tests of a node of your own against the plant, in one executor.

The public API (docs/testing.md, "Testing your own node"):

* :func:`run_graph` runs a scenario through the node graph in lockstep, your
  rclpy nodes in the roles you name (:data:`ROLES`), and returns a :class:`GraphRun`
  (``run.topic(name)``, ``run.summary``, ``run.exit_status``);
* :func:`controller_node` wraps a Python law (``reset(params)``, ``step(inputs)``;
  :mod:`halfev_ros.laws`) into a node for ``run_graph``; ``halfev-sim
  --controller`` runs the same class offline;
* the pytest plugin (:mod:`halfev_ros.testing.plugin`, registered through the
  ``pytest11`` entry point) gives the fixture ``halfev_graph``, which is
  ``run_graph`` with the rclpy default context and the temporary bags cleaned up.
"""

from halfev_ros.testing.graphrun import ROLES, run_graph
from halfev_ros.testing.law import controller_node
from halfev_ros.testing.result import GraphRun

__all__ = ["ROLES", "GraphRun", "controller_node", "run_graph"]
