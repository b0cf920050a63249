# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""``halfev-sweep bench``: sweep throughput with 1 and 2 workers (a short benchmark)."""

import argparse
import json
from collections.abc import Sequence

from halfev_ros.errors import UserError
from halfev_ros.sim.sweep.bench import format_throughput, throughput


def main(argv: Sequence[str] | None = None) -> int:
    """``halfev-sweep bench``: sweep throughput with 1 and 2 workers; the exit status."""
    ap = argparse.ArgumentParser(prog="halfev-sweep bench",
                                 description=(__doc__ or "").split("\n\n")[0])
    ap.add_argument("--scenario", default="short_test", help="scenario of every point")
    ap.add_argument("--points", type=int, default=32, help="points per sweep (default 32)")
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2],
                    help="local cluster sizes to measure (default 1 2)")
    ap.add_argument("--duration", type=float, default=None, help="sim time [s] of a point")
    ap.add_argument("--repeat", type=int, default=2,
                    help="passes of every measurement, the fastest counts (default 2)")
    ap.add_argument("--json", action="store_true", help="print the figures as JSON")
    args = ap.parse_args(argv)
    if args.points < 1 or args.repeat < 1 or any(n < 1 for n in args.workers):
        raise UserError("--points, --repeat and --workers must be >= 1")
    fig = throughput(args.scenario, args.points, tuple(args.workers), args.duration,
                     args.repeat)
    print(json.dumps(fig, indent=2) if args.json else format_throughput(fig))
    return 0
