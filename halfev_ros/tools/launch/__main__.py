# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""``python -m halfev_ros.tools.launch``: ``halfev-launch``."""

import sys

from halfev_ros.tools.launch.cli import main

sys.exit(main())
