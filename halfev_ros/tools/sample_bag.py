# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""``python -m halfev_ros.tools.sample_bag``: run the offline simulation and write its bag.

No ROS middleware is needed. Two kinds of output (see bags/README.md)::

    python -m halfev_ros.tools.sample_bag --sample bags/paper_2022_sample
    python -m halfev_ros.tools.sample_bag --out run1 --scenario short_test --duration 1

``--sample`` writes a sample log (every topic at full rate inside the windows,
outside them the speed-loop topics decimated and no current-loop topics);
``--out`` writes every message of the run. The encoding is
:mod:`halfev_ros.sim.bag`'s.
"""

import argparse
import math
import os
import sys
import time
from collections.abc import Sequence

from halfev_ros.errors import UserError
from halfev_ros.io import bag
from halfev_ros.sim import bag as offline_bag

PROG = "python -m halfev_ros.tools.sample_bag"


def _parse_window(text: str) -> tuple[float, float]:
    try:
        a, b = (float(x) for x in text.split(":"))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--window {text!r}: expected T0:T1 in s, e.g. 0:0.5") from None
    if not (math.isfinite(a) and math.isfinite(b)) or b <= a:
        raise argparse.ArgumentTypeError(f"--window {text!r}: expected T0 < T1 (s)")
    return a, b


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog=PROG,
        description="Run the offline simulation and write its trajectory as a rosbag2 MCAP bag.")
    dest = ap.add_mutually_exclusive_group(required=True)
    dest.add_argument("--out", help="bag directory to create with every message of the run")
    dest.add_argument("--sample", help="bag directory to create as a sample log: every topic "
                                       "at full rate inside the windows, outside them "
                                       "speed-loop topics decimated and no current-loop topics")
    ap.add_argument("--scenario", default="paper_2022",
                    help="scenario name in config/scenarios or a YAML path (default paper_2022)")
    ap.add_argument("--vehicle", default=None,
                    help="vehicle name or YAML path (default: the scenario's)")
    ap.add_argument("--duration", type=float, default=None,
                    help="sim time, s (default: the scenario's)")
    ap.add_argument("--window", action="append", type=_parse_window, metavar="T0:T1",
                    help="with --sample: keep every topic at full rate in this window, s "
                         "(repeatable; default: 0:0.5 and 0.5 s around the first deceleration "
                         "start)")
    ap.add_argument("--decimation", type=int, default=offline_bag.SAMPLE_DECIMATION,
                    help="with --sample: keep every N-th speed-loop tick outside the windows "
                         f"(default {offline_bag.SAMPLE_DECIMATION})")
    ap.add_argument("--compression", choices=bag.COMPRESSIONS, default="zstd",
                    help="MCAP chunk compression for --out (default zstd)")
    ap.add_argument("--namespace", default=offline_bag.DEFAULT_NAMESPACE,
                    help="topic namespace (default /, as halfev-launch)")
    return ap


def _simulate(args, target):
    """The offline run the arguments ask for, after checking the output is free."""
    from halfev_ros.config.params import ConfigError, load_config
    from halfev_ros.config.scenario import Scenario
    from halfev_ros.sim import runner as sim
    # Refuse an existing output before spending time on the simulation.
    if os.path.exists(target) and (not os.path.isdir(target) or os.listdir(target)):
        raise bag.BagError(f"bag output {target!r} already exists and is not an empty "
                           "directory; choose a new path")
    scenario = Scenario.load(args.scenario)
    config = load_config(args.vehicle or scenario.vehicle)
    if args.duration is not None and not args.duration > 0:
        raise ConfigError(f"--duration must be > 0 s, got {args.duration}")
    if args.sample and args.decimation < 1:
        raise ConfigError(f"--decimation must be >= 1, got {args.decimation}")
    return scenario, sim.run(config, scenario, args.duration)


def _write(args, target, scenario, result):
    if args.sample:
        return offline_bag.write_bag(
            result, target, "zstd", args.namespace,
            windows=args.window or offline_bag.default_sample_windows(scenario),
            speed_decimation=args.decimation, chunk_size=offline_bag.SAMPLE_CHUNK_SIZE,
            chunk_interval=offline_bag.SAMPLE_CHUNK_INTERVAL)
    return offline_bag.write_bag(result, target, args.compression, args.namespace)


def main(argv: Sequence[str] | None = None) -> int:
    """Write the bag the arguments ask for; returns the exit status (0 ok, 2 a user error)."""
    args = _parser().parse_args(argv)
    target = args.out or args.sample
    try:
        t0 = time.perf_counter()
        scenario, result = _simulate(args, target)
        t1 = time.perf_counter()
        counts = _write(args, target, scenario, result)
        t2 = time.perf_counter()
    except (UserError, ValueError, OSError) as exc:
        print(f"sample_bag: {exc}", file=sys.stderr)
        return 2
    size = os.path.getsize(bag.mcap_path(target))
    total = sum(counts.values())
    print(f"{target}: {total} messages, {size / 2**20:.1f} MiB; simulated in {t1 - t0:.1f} s, "
          f"written in {t2 - t1:.1f} s ({total / max(t2 - t1, 1e-9) / 1e6:.2f} M messages/s)")
    for topic, count in counts.items():
        print(f"  {topic}: {count}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
