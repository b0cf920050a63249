# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""``python -m halfev_ros.tools.report``: the same as ``halfev-report``."""

import sys

from halfev_ros.tools.report.cli import main

sys.exit(main())
