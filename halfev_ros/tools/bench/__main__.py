"""``python -m halfev_ros.tools.bench``: the benchmark and its child processes."""

import sys

from halfev_ros.tools.bench.cli import main

sys.exit(main())
