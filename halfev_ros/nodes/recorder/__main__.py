# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""``python -m halfev_ros.nodes.recorder``: the recorder node."""

import sys

from halfev_ros.nodes.recorder.node import main

sys.exit(main())
