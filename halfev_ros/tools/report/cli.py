# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""``halfev-report`` command line: parse, read the bag, summarize, draw, print.

Usage and the meaning of every figure and summary key: docs/report.md.
Exit status: 0 on success, 2 for a bad command line or a bag that is missing,
not a bag, truncated (run ``halfev-bag recover BAG``), lacks ``plant_state`` or
lacks the ``plant_state`` labels of its layout.
"""

import argparse
import json
import math
import os
import sys
from collections.abc import Callable, Sequence

from halfev_ros.io import bag
from halfev_ros.io.atomic import atomic_file
from halfev_ros.procexit import collect_once_at_exit
from halfev_ros.tools.output import quiet_broken_pipe
from halfev_ros.tools.report.common import (
    DEFAULT_OUT,
    FIGURES,
    LAYOUTS,
    Progress,
    ReportError,
    Window,
)
from halfev_ros.tools.report.figures import figure_plan, write_figures
from halfev_ros.tools.report.format import format_summary
from halfev_ros.tools.report.log import Log, open_log
from halfev_ros.tools.report.precheck import check_options, remove_stale
from halfev_ros.tools.report.source import check_bag
from halfev_ros.tools.report.summary import summarize
from halfev_ros.tools.report.tables import write_csv
from halfev_ros.tools.runargs import ToolParser


def parse_window(text: str) -> Window:
    """``"T0:T1"`` -> ``(T0, T1)`` in s; raises :class:`ReportError`."""
    parts = text.split(":")
    try:
        if len(parts) != 2:
            raise ValueError
        t0, t1 = float(parts[0]), float(parts[1])
    except ValueError:
        raise ReportError(f"--window {text!r}: expected T0:T1 in seconds, e.g. 0:0.05") from None
    if not (math.isfinite(t0) and math.isfinite(t1)):
        raise ReportError(f"--window {text!r}: expected finite times T0:T1 in seconds")
    if t1 <= t0:
        raise ReportError(f"--window {text!r}: expected T0 < T1 (s)")
    return t0, t1


def check_window(window: Window, log: Log) -> None:
    """:class:`ReportError` when ``window`` (s) lies wholly outside the log's time span
    (the figures would be blank)."""
    t0, t1 = float(log.t[0]), float(log.t[-1])
    if window[1] < t0 or window[0] > t1:
        raise ReportError(f"--window {window[0]:g}:{window[1]:g}: outside the log, which "
                          f"spans {t0:.3f} to {t1:.3f} s")


def _parser() -> ToolParser:
    ap = ToolParser(
        prog="halfev-report",
        description="Figures (paper Fig. 4 panels), a summary table and CSV files from a "
                    "halfev bag.")
    ap.add_argument("bag", nargs="+",
                    help="bag directory (or .mcap file) from the recorder or halfev-sim; "
                         "two or more: compare the runs (overlaid figures, a table of their "
                         "differences)")
    ap.add_argument("--out", default=DEFAULT_OUT, help=f"output directory (default {DEFAULT_OUT})")
    ap.add_argument("--window", metavar="T0:T1",
                    help="zoom every time axis (and the CSV files) to T0..T1 s, e.g. 0:0.05")
    ap.add_argument("--csv", metavar="TOPICS",
                    help="comma-separated topics to export, e.g. phase_currents,duty")
    ap.add_argument("--json", action="store_true", help="print the summary as JSON")
    ap.add_argument("--namespace", default=None,
                    help="namespace of the contract topics (default: the one stored in the bag)")
    ap.add_argument("--no-figures", action="store_true", help="summary (and CSV) only")
    ap.add_argument("--layout", choices=LAYOUTS, default=None,
                    help="vehicle layout of the figures and summary (default: the "
                         "plant.vehicle_layout stored in the bag)")
    ap.add_argument("--force", action="store_true",
                    help="compare runs of different scenarios or layouts too, aligned on time")
    return ap


def check_out(out: str) -> None:
    """:class:`ReportError` when ``--out`` exists and is not a directory."""
    if os.path.exists(out) and not os.path.isdir(out):
        raise ReportError(f"--out {out!r} exists and is not a directory")


def make_out(out: str) -> None:
    """Create the ``--out`` directory; :class:`ReportError` when that cannot be done."""
    check_out(out)
    try:
        os.makedirs(out, exist_ok=True)
    except OSError as exc:
        raise ReportError(f"--out {out!r}: cannot create it ({exc.strerror})") from None


def _compare(args: argparse.Namespace, window: Window | None,
             progress: Progress) -> Callable[[], None]:
    """``halfev-report A B [C ...]``: the comparison (:mod:`.compare`); returns what prints
    the result once the progress bar is gone."""
    from halfev_ros.tools.report import compare
    if args.csv is not None:
        raise ReportError("--csv exports the topics of one bag; give one bag, not "
                          f"{len(args.bag)}")
    check_out(args.out)
    for path in args.bag:
        check_bag(path)
    n = len(args.bag)
    progress.total = n * 6 + (0 if args.no_figures else len(compare.PANELS) + 1) + 1
    logs = []
    for path in args.bag:
        logs.append(open_log(path, args.namespace, progress, args.layout))
        if window is not None:
            check_window(window, logs[-1])
    compare.check_comparable(logs, args.force)
    runs, keys = compare.make_runs(logs, [summarize(log) for log in logs])
    table = compare.comparison_table(runs)
    make_out(args.out)
    written = compare.write_table(args.out, runs, keys, table, args.force)
    if not args.no_figures:
        written = compare.write_overlays(runs, args.out, window, progress,
                                         args.force) + written

    def finish() -> None:
        for r in runs:
            for warning in r.log.warnings:
                print(f"halfev-report: warning: {r.letter}: {warning}", file=sys.stderr)
        if args.json:
            print(json.dumps(compare.comparison_dict(runs, keys, table, args.force), indent=2))
        else:
            print(compare.format_comparison(runs, keys, table))
            for path in written:
                print(f"wrote {path}")
    return finish


def _single(args: argparse.Namespace, window: Window | None,
            progress: Progress) -> Callable[[], None]:
    """``halfev-report BAG``: summary, figures and CSV files; returns what prints the
    result once the progress bar is gone."""
    path = args.bag[0]
    csv_topics = [x.strip() for x in (args.csv or "").split(",") if x.strip()]
    if args.csv is not None and not csv_topics:
        raise ReportError("--csv: expected comma-separated topic names, "
                          "e.g. phase_currents,duty")
    # every option is checked before the bag is read (reading a long run takes a while)
    check_options(path, args.namespace, window, csv_topics, args.out)
    if args.force:
        raise ReportError("--force applies to a comparison of two or more bags")
    progress.total = 5 + (0 if args.no_figures else len(FIGURES) + 1) + len(csv_topics)
    log = open_log(path, args.namespace, progress, args.layout)
    if window is not None:
        check_window(window, log)
    if not args.no_figures:
        single, pages = figure_plan(log.layout)
        progress.total += len(single) + len(pages) - len(FIGURES) - 1
    summary = summarize(log)
    progress.step("summary")
    make_out(args.out)
    with atomic_file(os.path.join(args.out, "summary.json")) as f:
        json.dump(summary, f, indent=2)
    figures = [] if args.no_figures else write_figures(log, args.out, window, progress)
    tables = write_csv(log, csv_topics, args.out, window, progress)
    remove_stale(args.out, [*figures, "summary.json", *(p for p, _ in tables)])

    def finish() -> None:
        for warning in log.warnings:
            print(f"halfev-report: warning: {warning}", file=sys.stderr)
        if args.json:
            print(json.dumps(summary, indent=2))
        else:
            print(format_summary(summary))
            for name in figures:
                print(f"wrote {name}")
            print(f"wrote {os.path.join(args.out, 'summary.json')}")
            for name, rows in tables:
                print(f"wrote {name} ({rows} rows)")
    return finish


@quiet_broken_pipe
def main(argv: Sequence[object] | None = None) -> int:
    """Run ``halfev-report``; returns the exit code (0 ok, 2 user error)."""
    collect_once_at_exit()
    args = _parser().parse_args(None if argv is None else [str(a) for a in argv])
    progress = Progress(1)      # its total is set once the run's options are checked
    try:
        window = parse_window(args.window) if args.window else None
        run = _compare if len(args.bag) > 1 else _single
        finish = run(args, window, progress)
    except (ReportError, bag.BagError) as exc:
        message = str(exc)
    except OSError as exc:
        message = f"{exc.filename or ''}: {exc.strerror or exc}"
    else:
        progress.close()
        finish()
        return 0
    progress.close()
    print(f"halfev-report: {message}", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main())
