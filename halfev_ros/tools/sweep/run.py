# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""``halfev-sweep SPEC.yaml``: run a sweep, with a progress line on a terminal."""

import argparse
import os
import sys
import time
from collections.abc import Sequence
from typing import TextIO

from halfev_ros.errors import UserError
from halfev_ros.sim.sweep.executor import dask_client, execute, prepare
from halfev_ros.sim.sweep.spec import MAX_POINTS, load_spec
from halfev_ros.sim.sweep.table import CSV_NAME, PARQUET_NAME

PROG_NAME = "halfev-sweep"
# seconds between two redraws of the progress line
PROGRESS_INTERVAL = 0.2


class Progress:
    """``points done / total, rate, ETA, failures`` on one redrawn line of a terminal."""

    def __init__(self, stream: TextIO, skipped: int = 0) -> None:
        self.stream = stream
        self.skipped = skipped
        self.t0 = time.monotonic()
        self.shown = 0.0

    def __call__(self, done: int, total: int, failed: int) -> None:
        now = time.monotonic()
        if done < total and now - self.shown < PROGRESS_INTERVAL:
            return
        self.shown = now
        rate = done / max(now - self.t0, 1e-9)
        eta = (total - done) / rate if rate > 0 else float("inf")
        skipped = f" (+{self.skipped} done before)" if self.skipped else ""
        line = (f"{PROG_NAME}: {done}/{total} points{skipped}, {rate:.2f} points/s, "
                f"ETA {_duration(eta)}, {failed} failed")
        self.stream.write("\r" + line + "\x1b[K" + ("\n" if done == total else ""))
        self.stream.flush()


def _duration(seconds: float) -> str:
    if seconds == float("inf"):
        return "?"
    minutes, sec = divmod(int(round(seconds)), 60)
    return f"{minutes}:{sec:02d}" if minutes else f"{sec} s"


def _parse(argv: Sequence[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog=PROG_NAME, description="Parameter sweeps and Monte Carlo "
                                 "runs of the offline runner, on a Dask cluster (docs/sweep.md).",
                                 epilog="subcommands: 'halfev-sweep report DIR', "
                                        "'halfev-sweep bench' (see --help of each)")
    ap.add_argument("spec", help="sweep spec (YAML; docs/sweep.md)")
    ap.add_argument("--out", default=None,
                    help="output folder (default: ./sweep_<spec name>); resumes what it holds")
    ap.add_argument("--workers", type=int, default=None,
                    help="workers of the local Dask cluster (default: one per core)")
    ap.add_argument("--scheduler", default=None, metavar="ADDRESS",
                    help="use an existing Dask cluster, e.g. tcp://host:8786")
    ap.add_argument("--max-points", type=int, default=MAX_POINTS,
                    help=f"refuse a sweep of more points than this (default {MAX_POINTS}), "
                         "counted before anything is built")
    ap.add_argument("--retry-failed", action="store_true",
                    help="run the points again whose earlier row failed or diverged")
    args = ap.parse_args(argv)
    if args.max_points < 1:
        raise UserError(f"--max-points must be >= 1, got {args.max_points}")
    if args.workers is not None and args.workers < 1:
        raise UserError(f"--workers must be >= 1, got {args.workers}")
    if args.workers is not None and args.scheduler:
        raise UserError("--workers sizes the local cluster; with --scheduler the cluster "
                        "has its own workers")
    return args


def main(argv: Sequence[str] | None = None) -> int:
    """``halfev-sweep SPEC``: run (or resume) a sweep; the exit status."""
    args = _parse(argv)
    spec = load_spec(args.spec, args.max_points)
    out = args.out or f"sweep_{spec.name}"
    plan = prepare(spec, out, retry_failed=args.retry_failed)
    total = len(plan.points)
    if plan.skipped:
        print(f"{PROG_NAME}: {plan.skipped} of {total} points already done in {out}, skipped")
    if plan.todo:
        progress = Progress(sys.stderr, plan.skipped) if sys.stderr.isatty() else None
        with dask_client(args.workers, args.scheduler) as client:
            outcome = execute(plan, client, progress)
        ran, failed = outcome.ran, outcome.failed
    else:
        plan.table.close(plan.points)
        ran = failed = 0
    print(f"{PROG_NAME}: {total} points: {ran} run, {plan.skipped} skipped, {failed} failed; "
          f"results in {os.path.join(out, '')} ({PARQUET_NAME}, {CSV_NAME})")
    return 0
