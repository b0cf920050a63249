# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""``halfev-replay BAG``: play a recorded bag back, like ``ros2 bag play``.

Options mirror the replay node's ROS parameters (``ros2 run halfev_ros replay
--ros-args -p bag:=DIR ...``); ROS arguments after them are passed on.
"""

import os
import sys

from rclpy.parameter import Parameter

from halfev_ros.nodes.replay import INPUT_TOPICS, parse_remaps, run_replay
from halfev_ros.tools.runargs import ToolParser

# Default wait for subscribers [s]: longer than DDS discovery takes on one host.
WAIT_DEFAULT = 2.0


def main(argv=None):
    """``halfev-replay BAG [--rate R] [--loop] ...``: the same as ROS parameters."""
    parser = ToolParser(prog="halfev-replay", description=__doc__.split("\n\n")[0])
    parser.add_argument("bag", help="bag directory")
    parser.add_argument("--rate", type=float, default=1.0, help="speed factor (default 1)")
    parser.add_argument("--loop", action="store_true", help="replay again at the end")
    parser.add_argument("--start-offset", type=float, default=0.0, metavar="SEC",
                        help="skip this much log time at the start, s")
    parser.add_argument("--topics", default="", help="comma-separated topics to replay")
    parser.add_argument("--exclude", default="", help="comma-separated topics to skip")
    parser.add_argument("--remap", action="append", default=[], metavar="OLD:=NEW",
                        help="rename a recorded topic (repeatable)")
    parser.add_argument("--inputs-only", action="store_true",
                        help=f"replay only the graph inputs ({', '.join(INPUT_TOPICS)})")
    parser.add_argument("--clock-rate", type=float, default=0.0, metavar="HZ",
                        help="synthesize /clock when the bag has none (0: off)")
    parser.add_argument("--wait-for-subscribers", type=float, default=WAIT_DEFAULT,
                        metavar="SEC",
                        help="wait up to SEC for a subscriber on every replayed topic before "
                             f"starting (default {WAIT_DEFAULT:g}: DDS discovers a subscriber "
                             "some 0.3-0.9 s after it starts, and what is published before is "
                             "lost to it; 0: start at once)")
    parser.add_argument("--subscribers", type=int, default=1, metavar="N",
                        help="with --wait-for-subscribers: wait for N subscribers on every "
                             "replayed topic (default 1; driving a recording lockstep graph: 2, "
                             "its reader and the recorder)")
    ns, ros_args = parser.parse_known_args(argv)
    if ns.rate <= 0:
        parser.error("--rate must be > 0")
    if ns.start_offset < 0:
        parser.error("--start-offset must be >= 0")
    if ns.wait_for_subscribers < 0:
        parser.error("--wait-for-subscribers must be >= 0")
    if not 1 <= ns.subscribers <= 64:
        parser.error("--subscribers must be in 1..64")
    try:
        parse_remaps(ns.remap)
    except ValueError as exc:
        parser.error(str(exc))
    if not os.path.isdir(ns.bag):
        parser.error(f"bag directory {ns.bag!r} does not exist")

    def names(text):
        return [t for t in (s.strip() for s in text.split(",")) if t] or [""]

    overrides = [
        Parameter("bag", value=ns.bag), Parameter("rate", value=ns.rate),
        Parameter("loop", value=ns.loop), Parameter("start_offset", value=ns.start_offset),
        Parameter("topics", value=names(ns.topics)), Parameter("exclude", value=names(ns.exclude)),
        Parameter("remap", value=ns.remap or [""]),
        Parameter("inputs_only", value=ns.inputs_only),
        Parameter("clock_rate", value=ns.clock_rate),
        Parameter("wait_for_subscribers", value=ns.wait_for_subscribers),
        Parameter("subscribers", value=ns.subscribers),
    ]
    return run_replay(overrides, args=[sys.argv[0]] + ros_args)


if __name__ == "__main__":
    sys.exit(main())
