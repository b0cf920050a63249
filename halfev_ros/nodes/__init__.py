# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Thin rclpy adapters around the model objects, one node per module (plant and recorder:
packages of the same name)."""
