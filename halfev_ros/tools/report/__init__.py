# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""``halfev-report``: figures, a summary table and CSV files from a halfev bag.

    halfev-report BAG [--out DIR] [--window T0:T1] [--csv TOPICS] [--json] ...
    halfev-report A B [C ...] [--out DIR] [--force] ...   # runs side by side (.compare)

``BAG`` is a bag of the recorder node or of the offline runner (``halfev-sim --out
DIR``); both have the same topics. Every option, figure and summary key, and the
modules of this package in the order a run uses them (:mod:`.cli` first):
docs/report.md.
"""

from halfev_ros.tools.report.cli import main

__all__ = ["main"]
