# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Example of a user's own speed controller for the halfev_ros plant."""
