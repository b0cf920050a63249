"""``halfev-sim``: the offline runner from the command line.

``halfev-sim --scenario paper_2022 [--vehicle half_ev] --out DIR`` runs the same
model and controllers at the same rates as the node graph
(:mod:`halfev_ros.sim.runner`) and writes the trajectory plus a one-screen
summary.
"""

import argparse
import json
import os
import sys

from halfev_ros.config.faults import DivergenceError
from halfev_ros.config.params import ConfigError, load_config, parse_set
from halfev_ros.config.scenario import Scenario
from halfev_ros.sim.runner import run, write_npz
from halfev_ros.sim.summary import format_summary, summary


def load_run_inputs(args):
    scenario = Scenario.load(args.scenario)
    vehicle = args.vehicle or scenario.vehicle
    config = load_config(vehicle, parse_set(args.set), args.params or ())
    return config, scenario


def _parser():
    ap = argparse.ArgumentParser(prog="halfev-sim", description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", default="paper_2022",
                    help="scenario name in config/scenarios or a YAML path")
    ap.add_argument("--vehicle", default=None,
                    help="vehicle name in config/ or a YAML path (default: the scenario's)")
    ap.add_argument("--params", action="append", help="extra params file(s) in params-file shape")
    ap.add_argument("--set", action="append", metavar="NODE.KEY=VALUE",
                    help="override one parameter")
    ap.add_argument("--duration", type=float, default=None,
                    help="sim time [s] (default: the scenario's)")
    ap.add_argument("--out", default=None,
                    help="output directory (trajectory.npz, summary.json, bag)")
    ap.add_argument("--format", choices=("npz", "mcap", "both"), default="both",
                    help="trajectory format (mcap: a rosbag2 MCAP bag in OUT/bag)")
    ap.add_argument("--no-current-signals", action="store_true",
                    help="do not keep the current-loop signals (less memory, faster)")
    ap.add_argument("--json", action="store_true", help="print the summary as JSON")
    return ap


def main(argv=None):
    ap = _parser()
    args = ap.parse_args(argv)
    try:
        config, scenario = load_run_inputs(args)
        if args.duration is not None and not args.duration > 0:
            raise ConfigError(f"--duration must be > 0 s, got {args.duration}")
        res = run(config, scenario, args.duration, record_current=not args.no_current_signals)
    except ConfigError as exc:
        print(f"halfev-sim: {exc}", file=sys.stderr)
        return 2
    except DivergenceError as exc:
        print(f"halfev-sim: {exc} (try a smaller integration_step)", file=sys.stderr)
        return 1
    s = summary(res)
    if args.out:
        os.makedirs(args.out, exist_ok=True)
        if args.format in ("npz", "both"):
            write_npz(res, os.path.join(args.out, "trajectory.npz"))
        if args.format in ("mcap", "both"):
            from halfev_ros.sim.bag import write_bag
            write_bag(res, os.path.join(args.out, "bag"))
        with open(os.path.join(args.out, "summary.json"), "w", encoding="utf-8") as fh:
            json.dump(s, fh, indent=2)
    print(json.dumps(s, indent=2) if args.json else format_summary(s))
    return 0


if __name__ == "__main__":
    sys.exit(main())
