# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""``halfev-launch``: start the whole node graph (options and flow: :mod:`.cli`)."""

from halfev_ros.tools.launch.cli import (
    DEFAULT_RATE,
    build_vehicles,
    check_args,
    load_inputs,
    main,
    parse_args,
)
from halfev_ros.tools.launch.inprocess import launch_in_process, rejected_notes

__all__ = ("DEFAULT_RATE", "build_vehicles", "check_args", "launch_in_process", "load_inputs",
           "main", "parse_args", "rejected_notes")
