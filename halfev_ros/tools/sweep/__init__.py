# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""``halfev-sweep``: parameter sweeps and Monte Carlo runs of the offline runner on Dask.

    halfev-sweep SPEC.yaml [--out DIR] [--workers N] [--scheduler ADDRESS] [--retry-failed]
    halfev-sweep report DIR [--metric M] [--axes A B] [--pareto M1 M2] [--best K]
                            [--verify-graph K]
    halfev-sweep bench [--points N] [--scenario NAME]

Every point is checked before anything runs (a bad spec: one line, exit 2);
each finished point is a row of ``DIR/results.parquet`` and
``DIR/results.csv``; a second run with the same spec and ``--out`` skips the
points already done. docs/sweep.md is the guide.
"""

import sys
from collections.abc import Sequence

from halfev_ros.errors import UserError
from halfev_ros.procexit import collect_once_at_exit
from halfev_ros.tools.output import quiet_broken_pipe

PROG = "halfev-sweep"


@quiet_broken_pipe
def main(argv: Sequence[str] | None = None) -> int:
    """Run ``halfev-sweep`` (its ``report`` and ``bench`` subcommands too); the exit status."""
    collect_once_at_exit()
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        if argv and argv[0] == "report":
            from halfev_ros.tools.sweep.report import main as report_main
            return report_main(argv[1:])
        if argv and argv[0] == "bench":
            from halfev_ros.tools.sweep.bench import main as bench_main
            return bench_main(argv[1:])
        from halfev_ros.tools.sweep.run import main as run_main
        return run_main(argv)
    except UserError as exc:
        print(f"{PROG}: {exc}", file=sys.stderr)
        return exc.exit_code
    except OSError as exc:  # e.g. an output folder that cannot be written
        print(f"{PROG}: {exc.filename or ''}: {exc.strerror or exc}", file=sys.stderr)
        return UserError.exit_code
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted (finished points are in the results table)", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
