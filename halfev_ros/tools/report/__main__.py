"""``python -m halfev_ros.tools.report``: the same as ``halfev-report``."""

import sys

from halfev_ros.tools.report.cli import main

sys.exit(main())
