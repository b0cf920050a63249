# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""``halfev-replay BAG``: play a recorded bag back, like ``ros2 bag play``.

Options mirror the replay node's ROS parameters (``ros2 run halfev_ros replay
--ros-args -p bag:=DIR ...``); ROS arguments after them are passed on.
"""

import argparse
import os
import sys
import time
from collections.abc import Sequence

from rclpy.parameter import Parameter

from halfev_ros.io.foxglove import DEFAULT_ADDRESS, FoxgloveError, LiveView, parse_address
from halfev_ros.nodes.foxglove_bridge import DEFAULT_CURRENT_RATE
from halfev_ros.nodes.replay import INPUT_TOPICS, parse_remaps, run_replay
from halfev_ros.procexit import collect_once_at_exit
from halfev_ros.tools.runargs import ToolParser

# Default wait for subscribers [s]: longer than DDS discovery takes on one host.
WAIT_DEFAULT = 2.0
# wall time [s] the first client's other subscriptions get before the replay starts
SUBSCRIBE_SETTLE_S = 1.0
CLIENT_DRAIN_S = 2.0   # wall time [s] the served clients get for the queued tail before the end


def main(argv: Sequence[str] | None = None) -> int:
    """``halfev-replay BAG [--rate R] [--loop] ...``: the same as ROS parameters."""
    collect_once_at_exit()
    parser = ToolParser(prog="halfev-replay", description=(__doc__ or "").split("\n\n")[0])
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
    parser.add_argument("--foxglove", nargs="?", const=DEFAULT_ADDRESS, default=None,
                        metavar="[HOST:]PORT",
                        help="serve the bag to Foxglove over WebSocket instead of publishing "
                             f"it on ROS topics (default {DEFAULT_ADDRESS}; loopback only)")
    parser.add_argument("--current-rate", type=float, default=DEFAULT_CURRENT_RATE,
                        metavar="HZ",
                        help="with --foxglove: current-loop messages served per second of "
                             f"log time (default {DEFAULT_CURRENT_RATE:g}; 0: all)")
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
    if ns.foxglove is not None:
        return replay_foxglove(ns, parser)

    def names(text: str) -> list[str]:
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
    return run_replay(overrides, args=[sys.argv[0], *ros_args])


def replay_foxglove(ns: argparse.Namespace, parser: ToolParser) -> int:
    """``halfev-replay BAG --foxglove [HOST:]PORT``: the bag served to Foxglove (log time =
    the recorded sim time), once a client subscribes (up to --wait-for-subscribers s)."""
    from halfev_ros.io import bag
    from halfev_ros.io.foxglove import serve_bag
    if ns.current_rate < 0:
        parser.error("--current-rate must be >= 0")
    if ns.topics or ns.exclude or ns.remap or ns.inputs_only or ns.clock_rate:
        parser.error("--foxglove serves the whole bag: --topics, --exclude, --remap, "
                     "--inputs-only and --clock-rate do not apply")
    try:
        host, port = parse_address(ns.foxglove)
        bag.mcap_path(ns.bag)
        view = LiveView(host, port, bag.topic_types(ns.bag).items(), listen=True)
    except (FoxgloveError, bag.BagError) as exc:
        print(f"halfev-replay: {exc}", file=sys.stderr)
        return 2
    print(f"halfev-replay: serving {ns.bag} to Foxglove at {view.address}", flush=True)
    try:
        while True:
            if view.subscribed.wait(ns.wait_for_subscribers):
                # the rest of that client's subscriptions: a client that takes some
                # channels only (Foxglove's panels) starts the replay after this
                view.all_subscribed.wait(SUBSCRIBE_SETTLE_S)
            sent = serve_bag(view, ns.bag, ns.rate, ns.current_rate, ns.start_offset)
            if not ns.loop:
                break
        # the server sends from its own queue: closing at once would drop what a client
        # has not yet been sent (the bag's last messages on a loaded machine)
        time.sleep(CLIENT_DRAIN_S)
        print(f"halfev-replay: served {sent} messages", flush=True)
    except KeyboardInterrupt:
        print("halfev-replay: interrupted", file=sys.stderr)
        return 130
    except bag.BagError as exc:
        print(f"halfev-replay: {exc}", file=sys.stderr)
        return 2
    finally:
        view.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
