# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""``python -m halfev_ros.tools.bench``: the benchmark and its child processes."""

import sys

from halfev_ros.tools.bench.cli import main

sys.exit(main())
