# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""halfev_ros: a ROS 2 node graph simulating an EV drive ECU and the vehicle it drives."""

__version__ = "0.1.0"
