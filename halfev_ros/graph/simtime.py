# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""One pinned ``/clock`` reader for the sim-time nodes of a graph (:mod:`halfev_ros.nodes.simtime`,
where node processes find it too)."""

from halfev_ros.nodes.simtime import share_clock_subscription  # noqa: F401
