# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""``halfev-bag``: inspect, recover and export halfev bags (no ROS installation needed).

Commands::

    halfev-bag info BAG [--json]
    halfev-bag recover BAG
    halfev-bag export BAG --topics /ev/wheel_speed,/ev/phase_currents --out run.csv
    halfev-bag scenario BAG          # print the scenario YAML stored in the bag
    halfev-bag params BAG [--json]   # run-time parameter changes in /parameter_events

Every command checks the bag's CRCs first. Exit status: 0, or 2 for a bag
that is missing, not a bag, incomplete (killed recording), damaged or cannot
be written (recover on a full disk); the message says which and what to do.
"""

import argparse
import json
import sys
from collections.abc import Sequence

from halfev_ros.io import bag
from halfev_ros.procexit import collect_once_at_exit
from halfev_ros.tools.output import quiet_broken_pipe


def _info(ns: argparse.Namespace) -> int:
    try:
        data = bag.info(ns.bag)
    except bag.BagIncompleteError as exc:
        # A killed recording: say what a front-to-back read finds and how to fix it.
        counts, _, stopped = bag.scan(ns.bag)
        print(f"error: {exc}", file=sys.stderr)
        print(f"readable without index: {sum(counts.values())} messages "
              f"({stopped}); run: halfev-bag recover {ns.bag}", file=sys.stderr)
        return bag.BagError.exit_code
    if ns.json:
        print(json.dumps(data, indent=2, default=str))
    else:
        print(bag.format_info(data))
    return 0


def _recover(ns: argparse.Namespace) -> int:
    result = bag.recover(ns.bag, compression=ns.compression)
    if not result.recovered:
        print(f"{ns.bag}: already complete ({result.message_count} messages); nothing to do")
        return 0
    print(f"{ns.bag}: recovered {result.message_count} messages ({result.stopped})")
    for name, count in sorted(result.counts.items()):
        print(f"  {name}: {count}")
    for damage in result.dropped:
        print(f"  dropped chunk: {damage.describe()}")
    print(f"original kept as {result.truncated_path}")
    return 0


def _export(ns: argparse.Namespace) -> int:
    topics = [t.strip() for t in ns.topics.split(",") if t.strip()]
    if not topics:
        print("error: --topics needs at least one topic", file=sys.stderr)
        return 2
    rows = bag.export_csv(ns.bag, topics, ns.out)
    print(f"wrote {rows} rows to {ns.out}")
    return 0


def _scenario(ns: argparse.Namespace) -> int:
    _, f = bag.read_summary(ns.bag)   # a damaged or incomplete bag is said so, exit 2
    f.close()
    sc = bag.read_scenario(ns.bag)
    if not sc.text and not sc.name:
        print(f"error: bag {ns.bag!r} stores no scenario", file=sys.stderr)
        return bag.BagError.exit_code
    if sc.name:
        print(f"# scenario: {sc.name}")
    print(sc.text, end="" if sc.text.endswith("\n") else "\n")
    return 0


def _params(ns: argparse.Namespace) -> int:
    rows = bag.parameter_changes(ns.bag)
    if ns.json:
        print(json.dumps(rows, indent=2, default=str))
    else:
        print(bag.format_parameter_changes(rows))
    return 0


@quiet_broken_pipe
def main(argv: Sequence[str] | None = None) -> int:
    """Run ``halfev-bag``; returns the exit status (0 ok, 2 a missing or broken bag)."""
    collect_once_at_exit()
    parser = argparse.ArgumentParser(prog="halfev-bag", description=(__doc__ or "").split("\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("info", help="topics, types, counts and duration (like ros2 bag info)")
    p.add_argument("bag")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(func=_info)
    p = sub.add_parser("recover", help="make a killed recording readable "
                                       "(keeps the original as *.mcap.truncated)")
    p.add_argument("bag")
    p.add_argument("--compression", choices=bag.COMPRESSIONS, default="zstd")
    p.set_defaults(func=_recover)
    p = sub.add_parser("export", help="numeric topics to CSV (sample and hold on log time)")
    p.add_argument("bag")
    p.add_argument("--topics", required=True, help="comma-separated topic names")
    p.add_argument("--out", required=True, help="CSV file to write")
    p.set_defaults(func=_export)
    p = sub.add_parser("scenario", help="print the scenario stored in the bag")
    p.add_argument("bag")
    p.set_defaults(func=_scenario)
    p = sub.add_parser("params", help="run-time parameter changes recorded on "
                                      "/parameter_events (sim time, node, parameter, value)")
    p.add_argument("bag")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(func=_params)
    ns = parser.parse_args(argv)
    try:
        return ns.func(ns)
    except BrokenPipeError:
        raise   # the reader of stdout went away (| head): not a bad bag
    except bag.BagError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return exc.exit_code
    except OSError as exc:
        print(f"error: {exc.filename or ns.bag}: {exc.strerror} (errno {exc.errno})",
              file=sys.stderr)
        return bag.BagError.exit_code


if __name__ == "__main__":
    sys.exit(main())
