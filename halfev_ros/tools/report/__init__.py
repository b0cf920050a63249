# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""``halfev-report``: figures, a summary table and CSV files from a halfev bag.

Usage::

    halfev-report BAG [--out DIR] [--window T0:T1] [--csv TOPICS] [--json]
                      [--namespace NS] [--no-figures] [--layout LAYOUT]
    halfev-report A B [C ...] [--out DIR] [--force] ...   # runs side by side (.compare)

``BAG`` is a bag written by the recorder node or by the offline runner
(``halfev-sim --out DIR``, :mod:`halfev_ros.sim.bag`); both have the same
topics. docs/report.md describes the options, every figure and every summary key.

Modules, in the order a run uses them:

* :mod:`.cli` -- the command line (:func:`main`);
* :mod:`.source`, :mod:`.stored`, :mod:`.log` -- the bag: topics, the stored scenario
  and parameters, and the :class:`~.log.Log` of arrays the rest works on;
* :mod:`.summary` (half_ev), :mod:`.three_wheeler`, :mod:`.motor_bench` -- the summary
  figures and the panels of each vehicle layout; :mod:`.format` prints the summary;
* :mod:`.draw`, :mod:`.panels`, :mod:`.figures` -- drawing the PNG files;
* :mod:`.tables` -- CSV export; :mod:`.common` -- what they share.
"""

from halfev_ros.tools.report.cli import main

__all__ = ["main"]
