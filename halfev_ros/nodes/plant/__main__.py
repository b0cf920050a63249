# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""``python -m halfev_ros.nodes.plant``: the plant node."""

from halfev_ros.nodes.plant.node import main

raise SystemExit(main())
