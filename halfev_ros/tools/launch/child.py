# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""One vehicle of ``halfev-launch`` in a process of its own (started by :mod:`.vehicles`)."""

import json
import sys
from collections.abc import Sequence

from halfev_ros.rosenv import apply_safe_defaults
from halfev_ros.tools.launch.inprocess import PROG, launch_in_process


def main(argv: Sequence[str] | None = None) -> int:
    """Run the vehicle of the plan file ``argv[0]`` (:func:`.vehicles.write_plan`) in this
    process; returns the exit status of :func:`launch_in_process`."""
    args = sys.argv[1:] if argv is None else list(argv)
    if len(args) != 1:
        print(f"{PROG}: a vehicle process takes one plan file, got {args}", file=sys.stderr)
        return 2
    apply_safe_defaults()
    with open(args[0], encoding="utf-8") as fh:
        plan = json.load(fh)
    ns, params = plan["vehicle"]
    recs = [(r_ns, rp) for r_ns, rp in plan["recorders"]]
    return launch_in_process([(ns, params)], recs, False, plan["wall_limit"])


if __name__ == "__main__":
    sys.exit(main())
