# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""``halfev-bench``: throughput of the node graph against the bare middleware limit.

The command line and its documentation are in :mod:`halfev_ros.tools.bench.cli`;
``docs/performance.md`` explains every figure.
"""

from halfev_ros.tools.bench.cli import main

__all__ = ["main"]
